//! The PPO update (paper §3.5, eqs. 15–18; CleanRL's loop): epochs over shuffled
//! minibatches of the clipped surrogate, the (optionally clipped) value loss and the entropy
//! bonus, one Adam step per minibatch after global gradient-norm clipping.

use burn::module::{ModuleVisitor, Param};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use rand::seq::SliceRandom;
use rand_pcg::Pcg64Mcg;

use crate::agents::ppo::config::PpoConfig;
use crate::agents::ppo::gaussian::LN_SQRT_2PI;
use crate::agents::ppo::network::ActorCritic;

/// A rollout flattened for the update, all rows in the same order.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// Normalised observations, `len × obs_dim`.
    pub obs: Vec<f32>,
    /// Raw (unclipped) sampled actions, `len × act_dim`.
    pub actions: Vec<f32>,
    /// Log-probabilities of the actions under the rollout policy.
    pub log_probs: Vec<f32>,
    /// GAE advantages.
    pub advantages: Vec<f32>,
    /// GAE returns (advantages + values).
    pub returns: Vec<f32>,
    /// Values under the rollout critic.
    pub values: Vec<f32>,
}

impl Batch {
    /// Rows.
    pub fn len(&self) -> usize {
        self.log_probs.len()
    }
    /// No rows.
    pub fn is_empty(&self) -> bool {
        self.log_probs.is_empty()
    }
}

/// Means over the minibatches of the last epoch run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    /// Clipped surrogate loss.
    pub policy_loss: f64,
    /// Value loss.
    pub value_loss: f64,
    /// Policy entropy.
    pub entropy: f64,
    /// Approximate KL(old‖new).
    pub approx_kl: f64,
    /// Share of clipped ratios.
    pub clip_fraction: f64,
    /// Global gradient norm before clipping, mean over all minibatch steps.
    pub grad_norm: f64,
    /// Epochs run (fewer than scheduled when `target_kl` stopped them).
    pub epochs: usize,
}

/// The loss produced a NaN or infinity at this epoch / minibatch.
#[derive(Debug, Clone, Copy)]
pub struct NonFinite {
    /// Epoch (from 0).
    pub epoch: usize,
    /// Minibatch within the epoch (from 0).
    pub minibatch: usize,
}

/// Sums the squared gradients of every parameter.
struct SquaredNorm<'a> {
    grads: &'a GradientsParams,
    total: Option<Tensor<1>>,
}

impl ModuleVisitor for SquaredNorm<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.get::<D>(param.id) {
            let sq = g.square().sum();
            self.total = Some(match self.total.take() {
                Some(t) => t + sq,
                None => sq,
            });
        }
    }
}

/// Multiplies every gradient by `factor`.
struct ScaleGrads<'a> {
    grads: &'a mut GradientsParams,
    factor: f32,
}

impl ModuleVisitor for ScaleGrads<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.remove::<D>(param.id) {
            self.grads
                .register::<D>(param.id, g.mul_scalar(self.factor));
        }
    }
}

/// Clips the gradients to a global L2 norm of `max_norm` over all parameters together
/// (PyTorch's `clip_grad_norm_`; burn's built-in clipping is per tensor). Returns the norm
/// before clipping.
pub fn clip_global_norm(model: &ActorCritic, grads: &mut GradientsParams, max_norm: f64) -> f64 {
    let mut v = SquaredNorm { grads, total: None };
    model.visit(&mut v);
    let norm = v
        .total
        .map(|t| (t.into_scalar::<f32>() as f64).sqrt())
        .unwrap_or(0.0);
    let factor = max_norm / (norm + 1e-6);
    if factor < 1.0 {
        let mut s = ScaleGrads {
            grads,
            factor: factor as f32,
        };
        model.visit(&mut s);
    }
    norm
}

fn gather(src: &[f32], width: usize, idx: &[usize]) -> Vec<f32> {
    let mut out = Vec::with_capacity(idx.len() * width);
    for &i in idx {
        out.extend_from_slice(&src[i * width..(i + 1) * width]);
    }
    out
}

/// The per-minibatch PPO loss terms.
pub struct Losses {
    /// The total loss that is differentiated.
    pub total: Tensor<1>,
    /// Clipped surrogate term.
    pub policy: Tensor<1>,
    /// Value term (before its coefficient).
    pub value: Tensor<1>,
    /// Entropy (before its coefficient).
    pub entropy: Tensor<1>,
    /// k3 KL estimate (no gradient).
    pub approx_kl: Tensor<1>,
    /// Share of clipped ratios (no gradient).
    pub clip_fraction: Tensor<1>,
}

/// Minibatch tensors.
pub struct Minibatch {
    /// Normalised observations.
    pub obs: Tensor<2>,
    /// Raw sampled actions.
    pub actions: Tensor<2>,
    /// Log-probabilities under the rollout policy.
    pub old_log_probs: Tensor<1>,
    /// Advantages (normalised inside the loss when `norm_adv`).
    pub advantages: Tensor<1>,
    /// Returns.
    pub returns: Tensor<1>,
    /// Values under the rollout critic.
    pub old_values: Tensor<1>,
}

/// The PPO objective on one minibatch:
/// `L = −E[min(r·A, clip(r, 1−ε, 1+ε)·A)] − β·H + c_v·L_V` (paper eqs. 16–18, CleanRL),
/// with `r = exp(log π(a|s) − log π_old(a|s))` and
/// `L_V = ½·E[max((V − R)², (V_old + clip(V − V_old, ±ε) − R)²)]` when value clipping is on.
pub fn losses(model: &ActorCritic, mb: &Minibatch, cfg: &PpoConfig) -> Losses {
    let m = mb.obs.dims()[0];
    let eps = cfg.clip_coef as f32;
    let mean = model.actor.forward(mb.obs.clone());
    let log_std = model.log_std.val();
    let act_dim = log_std.dims()[0];
    let log_std2 = log_std.clone().reshape([1, act_dim]);
    // log N(a; μ, σ²) = −½((a − μ)/σ)² − log σ − ln √(2π), summed over components.
    let z = (mb.actions.clone() - mean) / log_std2.clone().exp();
    let log_prob = (z.square().mul_scalar(-0.5) - log_std2)
        .sum_dim(1)
        .reshape([m])
        .sub_scalar(LN_SQRT_2PI as f32 * act_dim as f32);
    // H = Σ (log σ + ½ + ln √(2π)), state independent.
    let entropy = log_std
        .sum()
        .add_scalar((0.5 + LN_SQRT_2PI) as f32 * act_dim as f32);

    let log_ratio = log_prob - mb.old_log_probs.clone();
    let ratio = log_ratio.clone().exp();
    let mut adv = mb.advantages.clone();
    if cfg.norm_adv && m > 1 {
        let mu = adv.clone().mean();
        let var = (adv.clone() - mu.clone())
            .square()
            .sum()
            .div_scalar((m - 1) as f32);
        adv = (adv - mu) / var.sqrt().add_scalar(1e-8);
    }
    let pg1 = adv.clone().neg() * ratio.clone();
    let pg2 = adv.neg() * ratio.clone().clamp(1.0 - eps, 1.0 + eps);
    let policy = pg1.max_pair(pg2).mean();

    let value = model.critic.forward(mb.obs.clone()).reshape([m]);
    let value_loss = if cfg.clip_vloss {
        let unclipped = (value.clone() - mb.returns.clone()).square();
        let clipped = mb.old_values.clone() + (value - mb.old_values.clone()).clamp(-eps, eps);
        let clipped = (clipped - mb.returns.clone()).square();
        unclipped.max_pair(clipped).mean().mul_scalar(0.5)
    } else {
        (value - mb.returns.clone()).square().mean().mul_scalar(0.5)
    };

    let total = policy.clone() - entropy.clone().mul_scalar(cfg.ent_coef as f32)
        + value_loss.clone().mul_scalar(cfg.vf_coef as f32);
    // Diagnostics (no gradient needed): k3 estimator of KL(old‖new), clipped share.
    let approx_kl = ((ratio.clone() - 1.0) - log_ratio).mean().detach();
    let clip_fraction = (ratio - 1.0)
        .abs()
        .greater_elem(eps)
        .float()
        .mean()
        .detach();
    Losses {
        total,
        policy,
        value: value_loss,
        entropy,
        approx_kl,
        clip_fraction,
    }
}

/// Runs the epochs of one PPO update and returns the updated model.
pub fn update(
    mut model: ActorCritic,
    optim: &mut ModuleOptimizer,
    batch: &Batch,
    cfg: &PpoConfig,
    lr: f64,
    rng: &mut Pcg64Mcg,
    device: &Device,
) -> Result<(ActorCritic, UpdateStats), NonFinite> {
    let n = batch.len();
    let mb_size = cfg.minibatch_size().max(1);
    let (d, a) = (batch.obs_dim, batch.act_dim);
    let mut order: Vec<usize> = (0..n).collect();
    let mut stats = UpdateStats::default();
    let mut grad_norm_sum = 0.0;
    let mut steps = 0usize;
    for epoch in 0..cfg.update_epochs {
        order.shuffle(rng);
        let mut sums = [0.0f64; 5];
        let mut count = 0usize;
        for (k, idx) in order.chunks(mb_size).enumerate() {
            let m = idx.len();
            let t2 =
                |v: Vec<f32>, w: usize| Tensor::<2>::from_data(TensorData::new(v, [m, w]), device);
            let t1 = |v: Vec<f32>| Tensor::<1>::from_data(TensorData::new(v, [m]), device);
            let pick = |src: &[f32]| idx.iter().map(|&i| src[i]).collect::<Vec<f32>>();
            let mb = Minibatch {
                obs: t2(gather(&batch.obs, d, idx), d),
                actions: t2(gather(&batch.actions, a, idx), a),
                old_log_probs: t1(pick(&batch.log_probs)),
                advantages: t1(pick(&batch.advantages)),
                returns: t1(pick(&batch.returns)),
                old_values: t1(pick(&batch.values)),
            };
            let l = losses(&model, &mb, cfg);
            let total = l.total.clone().into_scalar::<f32>();
            if !total.is_finite() {
                return Err(NonFinite {
                    epoch,
                    minibatch: k,
                });
            }
            let mut grads = GradientsParams::from_grads(l.total.backward(), &model);
            grad_norm_sum += clip_global_norm(&model, &mut grads, cfg.max_grad_norm);
            steps += 1;
            model = optim.step(lr, model, grads);
            sums[0] += l.policy.into_scalar::<f32>() as f64;
            sums[1] += l.value.into_scalar::<f32>() as f64;
            sums[2] += l.entropy.into_scalar::<f32>() as f64;
            sums[3] += l.approx_kl.into_scalar::<f32>() as f64;
            sums[4] += l.clip_fraction.into_scalar::<f32>() as f64;
            count += 1;
        }
        let c = count.max(1) as f64;
        stats = UpdateStats {
            policy_loss: sums[0] / c,
            value_loss: sums[1] / c,
            entropy: sums[2] / c,
            approx_kl: sums[3] / c,
            clip_fraction: sums[4] / c,
            grad_norm: 0.0,
            epochs: epoch + 1,
        };
        if let Some(kl) = cfg.target_kl
            && stats.approx_kl > kl
        {
            break;
        }
    }
    stats.grad_norm = grad_norm_sum / steps.max(1) as f64;
    Ok((model, stats))
}
