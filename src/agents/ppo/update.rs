//! The PPO update (paper §3.5, eqs. 15–18; CleanRL's loop): epochs over shuffled
//! minibatches of the clipped surrogate, the (optionally clipped) value loss and the entropy
//! bonus, one Adam step per minibatch after global gradient-norm clipping.
//!
//! The gradient comes from [`fused::loss_and_grads`], derived by hand for this network;
//! [`losses`] is the same objective in burn's tensor ops, the reference it is tested against.
//! The parameters stay burn `Param`s between updates; within one, Adam ([`Adam`], burn's
//! arithmetic bit for bit) steps flat copies of them.

use std::time::{Duration, Instant};

use burn::prelude::*;
use rand::seq::SliceRandom;
use rand_pcg::Pcg64Mcg;

use crate::agents::nn::adam::Adam;
use crate::agents::nn::flat::MlpParams;
use crate::agents::nn::team::{self, Team};
use crate::agents::ppo::config::PpoConfig;
use crate::agents::ppo::fused::{self, LossGrads, MinibatchData, Params};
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
    /// GAE cost returns (PPO-Lagrangian; empty otherwise).
    pub cost_returns: Vec<f32>,
    /// Cost values under the rollout's cost critic (PPO-Lagrangian; empty otherwise).
    pub cost_values: Vec<f32>,
    /// Width of the critic's own input rows (MAPPO; 0: the critic reads `obs`).
    pub critic_dim: usize,
    /// The critic's input rows, `len × critic_dim` (MAPPO; empty otherwise).
    pub critic_obs: Vec<f32>,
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

    /// Keeps the rows where `keep` is true, in order (a multi-agent rollout drops the rows of
    /// aircraft that had left); `also` is a per-row vector compacted with them (the cost
    /// advantages).
    pub fn keep_rows(&mut self, keep: &[bool], also: Option<&mut Vec<f32>>) {
        assert_eq!(keep.len(), self.len(), "one flag per row");
        fn rows<T: Copy>(v: &mut Vec<T>, width: usize, keep: &[bool]) {
            if v.is_empty() {
                return;
            }
            let mut out = Vec::with_capacity(v.len());
            for (chunk, &k) in v.chunks_exact(width).zip(keep) {
                if k {
                    out.extend_from_slice(chunk);
                }
            }
            *v = out;
        }
        let (d, a) = (self.obs_dim, self.act_dim);
        rows(&mut self.obs, d, keep);
        if self.critic_dim > 0 {
            rows(&mut self.critic_obs, self.critic_dim, keep);
        }
        rows(&mut self.actions, a, keep);
        rows(&mut self.log_probs, 1, keep);
        rows(&mut self.advantages, 1, keep);
        rows(&mut self.returns, 1, keep);
        rows(&mut self.values, 1, keep);
        rows(&mut self.cost_returns, 1, keep);
        rows(&mut self.cost_values, 1, keep);
        if let Some(v) = also {
            rows(v, 1, keep);
        }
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
    /// The cost critic's value loss (PPO-Lagrangian; 0 otherwise).
    pub cost_value_loss: f64,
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

/// The per-minibatch PPO loss terms.
pub struct Losses {
    /// The total loss that is differentiated.
    pub total: Tensor<1>,
    /// Clipped surrogate term.
    pub policy: Tensor<1>,
    /// Value term (before its coefficient).
    pub value: Tensor<1>,
    /// The cost critic's value term (PPO-Lagrangian).
    pub cost_value: Option<Tensor<1>>,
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
    /// The critic's own input (MAPPO; `None`: the critic reads `obs`).
    pub critic_obs: Option<Tensor<2>>,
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
    /// Cost returns and old cost values (PPO-Lagrangian).
    pub cost: Option<(Tensor<1>, Tensor<1>)>,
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

    let value_term = |value: Tensor<1>, returns: &Tensor<1>, old: &Tensor<1>| {
        if cfg.clip_vloss {
            let unclipped = (value.clone() - returns.clone()).square();
            let clipped = old.clone() + (value - old.clone()).clamp(-eps, eps);
            let clipped = (clipped - returns.clone()).square();
            unclipped.max_pair(clipped).mean().mul_scalar(0.5)
        } else {
            (value - returns.clone()).square().mean().mul_scalar(0.5)
        }
    };
    let critic_in = mb.critic_obs.clone().unwrap_or_else(|| mb.obs.clone());
    let value = model.critic.forward(critic_in.clone()).reshape([m]);
    let value_loss = value_term(value, &mb.returns, &mb.old_values);

    let mut total = policy.clone() - entropy.clone().mul_scalar(cfg.ent_coef as f32)
        + value_loss.clone().mul_scalar(cfg.vf_coef as f32);
    let cost_value = match (&model.cost_critic, &mb.cost) {
        (Some(cc), Some((returns, old))) => {
            let v = value_term(cc.forward(critic_in).reshape([m]), returns, old);
            total = total + v.clone().mul_scalar(cfg.vf_coef as f32);
            Some(v)
        }
        _ => None,
    };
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
        cost_value,
        entropy,
        approx_kl,
        clip_fraction,
    }
}

/// Where an update's time goes.
#[derive(Debug, Clone, Copy, Default)]
pub struct UpdateTimings {
    /// Gathering minibatch rows, normalising advantages, reading the weights.
    pub gather: Duration,
    /// The loss gradient (forward, loss terms, backward), wall clock.
    pub gradient: Duration,
    /// Of which forward passes and loss terms, summed over the threads.
    pub forward: Duration,
    /// Of which backward passes, summed over the threads.
    pub backward: Duration,
    /// The global gradient-norm clip.
    pub clip: Duration,
    /// Adam, and writing the weights back into the burn model.
    pub optimizer: Duration,
}

/// Runs the epochs of one PPO update and returns the updated model: per minibatch, the
/// hand-derived loss gradient ([`fused::loss_and_grads`], on `threads` threads), the
/// global-norm clip, and one Adam step ([`Adam`], burn's arithmetic) on flat copies of the
/// weights, which go back into the burn parameters at the end.
#[allow(clippy::too_many_arguments)]
pub fn update(
    model: ActorCritic,
    adam: &mut Adam,
    batch: &Batch,
    cfg: &PpoConfig,
    lr: f64,
    rng: &mut Pcg64Mcg,
    threads: usize,
    timings: &mut UpdateTimings,
) -> Result<(ActorCritic, UpdateStats), NonFinite> {
    // More threads than row chunks would only spin.
    team::with_team(threads.clamp(1, fused::CHUNKS), |team| {
        update_with(model, adam, batch, cfg, lr, rng, team, timings)
    })
}

#[allow(clippy::too_many_arguments)]
fn update_with(
    mut model: ActorCritic,
    adam: &mut Adam,
    batch: &Batch,
    cfg: &PpoConfig,
    lr: f64,
    rng: &mut Pcg64Mcg,
    team: &Team,
    timings: &mut UpdateTimings,
) -> Result<(ActorCritic, UpdateStats), NonFinite> {
    let n = batch.len();
    // A full batch splits as configured; a multi-agent batch with rows dropped keeps the
    // number of minibatches (each ⌈n / num_minibatches⌉ rows, the last one shorter).
    let mb_size = if n == cfg.batch_size() {
        cfg.minibatch_size().max(1)
    } else {
        n.div_ceil(cfg.num_minibatches.max(1)).max(1)
    };
    let (d, a) = (batch.obs_dim, batch.act_dim);
    let mut order: Vec<usize> = (0..n).collect();
    let mut stats = UpdateStats::default();
    let mut grad_norm_sum = 0.0;
    let mut steps = 0usize;
    let fast = fused::covers(&model.shapes());
    let t_read = Instant::now();
    let mut params = Params::from_model(&model);
    timings.gather += t_read.elapsed();
    // Minibatch buffers, reused.
    let mut obs = Vec::with_capacity(mb_size * d);
    let dc = batch.critic_dim;
    let mut critic_obs = Vec::with_capacity(mb_size * dc);
    let mut actions = Vec::with_capacity(mb_size * a);
    let (mut old_lp, mut adv, mut ret, mut old_v) = (
        Vec::with_capacity(mb_size),
        Vec::with_capacity(mb_size),
        Vec::with_capacity(mb_size),
        Vec::with_capacity(mb_size),
    );
    let lagrangian = !batch.cost_returns.is_empty();
    let (mut cost_ret, mut cost_v) = (Vec::new(), Vec::new());
    for epoch in 0..cfg.update_epochs {
        order.shuffle(rng);
        let mut sums = [0.0f64; 6];
        let mut count = 0usize;
        for (k, idx) in order.chunks(mb_size).enumerate() {
            let t0 = Instant::now();
            obs.clear();
            critic_obs.clear();
            actions.clear();
            old_lp.clear();
            adv.clear();
            ret.clear();
            old_v.clear();
            cost_ret.clear();
            cost_v.clear();
            for &i in idx {
                obs.extend_from_slice(&batch.obs[i * d..(i + 1) * d]);
                if dc > 0 {
                    critic_obs.extend_from_slice(&batch.critic_obs[i * dc..(i + 1) * dc]);
                }
                actions.extend_from_slice(&batch.actions[i * a..(i + 1) * a]);
                old_lp.push(batch.log_probs[i]);
                adv.push(batch.advantages[i]);
                ret.push(batch.returns[i]);
                old_v.push(batch.values[i]);
                if lagrangian {
                    cost_ret.push(batch.cost_returns[i]);
                    cost_v.push(batch.cost_values[i]);
                }
            }
            if cfg.norm_adv {
                normalize_advantages(&mut adv);
            }
            let mb = MinibatchData {
                obs_dim: d,
                act_dim: a,
                obs: &obs,
                critic_obs: (dc > 0).then_some((critic_obs.as_slice(), dc)),
                actions: &actions,
                old_log_probs: &old_lp,
                advantages: &adv,
                returns: &ret,
                old_values: &old_v,
                clip_coef: cfg.clip_coef as f32,
                clip_vloss: cfg.clip_vloss,
                ent_coef: cfg.ent_coef as f32,
                vf_coef: cfg.vf_coef as f32,
                cost: lagrangian.then_some(fused::CostTargets {
                    returns: &cost_ret,
                    old_values: &cost_v,
                }),
            };
            let tg = Instant::now();
            timings.gather += tg - t0;
            let mut g = if fast {
                fused::loss_and_grads_with_cost(
                    &params.actor,
                    &params.critic,
                    &params.log_std,
                    params.cost_critic.as_ref(),
                    &mb,
                    team,
                )
            } else {
                // Any other shape: the same loss in burn's tensor ops, differentiated by
                // burn's autodiff, on the weights as Adam left them.
                model = model.with_params(&params);
                autodiff_loss_and_grads(&model, &mb)
            };
            timings.gradient += tg.elapsed();
            timings.forward += g.forward;
            timings.backward += g.backward;
            if !g.total.is_finite() {
                return Err(NonFinite {
                    epoch,
                    minibatch: k,
                });
            }
            let t1 = Instant::now();
            grad_norm_sum += clip_global_norm(&mut g, cfg.max_grad_norm);
            steps += 1;
            let t2 = Instant::now();
            timings.clip += t2 - t1;
            adam.step(lr, &mut params.tensors_mut(), &g.tensors());
            timings.optimizer += t2.elapsed();
            sums[0] += g.policy_loss;
            sums[1] += g.value_loss;
            sums[2] += g.entropy;
            sums[3] += g.approx_kl;
            sums[4] += g.clip_fraction;
            sums[5] += g.cost_value_loss;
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
            cost_value_loss: sums[5] / c,
            epochs: epoch + 1,
        };
        if let Some(kl) = cfg.target_kl
            && stats.approx_kl > kl
        {
            break;
        }
    }
    stats.grad_norm = grad_norm_sum / steps.max(1) as f64;
    let t_write = Instant::now();
    let model = model.with_params(&params);
    timings.optimizer += t_write.elapsed();
    Ok((model, stats))
}

/// The loss terms and every parameter's gradient of one minibatch through burn's autodiff
/// ([`losses`] then `backward`), in the flat layout the fast path returns, for the shapes
/// [`fused::covers`] does not. `mb`'s advantages are already normalised when the schedule
/// says so.
pub fn autodiff_loss_and_grads(model: &ActorCritic, mb: &MinibatchData) -> LossGrads {
    use burn::optim::GradientsParams;
    let t0 = Instant::now();
    let device = model.log_std.val().device();
    let m = mb.old_log_probs.len();
    let t1 = |v: &[f32]| Tensor::<1>::from_data(TensorData::new(v.to_vec(), [m]), &device);
    let batch = Minibatch {
        obs: Tensor::<2>::from_data(TensorData::new(mb.obs.to_vec(), [m, mb.obs_dim]), &device),
        critic_obs: mb
            .critic_obs
            .map(|(c, w)| Tensor::<2>::from_data(TensorData::new(c.to_vec(), [m, w]), &device)),
        actions: Tensor::<2>::from_data(
            TensorData::new(mb.actions.to_vec(), [m, mb.act_dim]),
            &device,
        ),
        old_log_probs: t1(mb.old_log_probs),
        advantages: t1(mb.advantages),
        returns: t1(mb.returns),
        old_values: t1(mb.old_values),
        cost: mb.cost.map(|c| (t1(c.returns), t1(c.old_values))),
    };
    let cfg = PpoConfig {
        clip_coef: mb.clip_coef as f64,
        clip_vloss: mb.clip_vloss,
        ent_coef: mb.ent_coef as f64,
        vf_coef: mb.vf_coef as f64,
        norm_adv: false,
        ..PpoConfig::default()
    };
    let l = losses(model, &batch, &cfg);
    let scalar = |t: &Tensor<1>| t.clone().into_scalar::<f32>() as f64;
    let cost_value_loss = l.cost_value.as_ref().map_or(0.0, scalar);
    let (total, policy_loss, value_loss, entropy, approx_kl, clip_fraction) = (
        scalar(&l.total),
        scalar(&l.policy),
        scalar(&l.value),
        scalar(&l.entropy),
        scalar(&l.approx_kl),
        scalar(&l.clip_fraction),
    );
    let forward = t0.elapsed();
    let t1 = Instant::now();
    let grads = GradientsParams::from_grads(l.total.backward(), model);
    let read1 = |id, len: usize| -> Vec<f32> {
        grads
            .get::<1>(id)
            .map(|t| t.into_data().try_into_vec::<f32>().expect("f32 gradients"))
            .unwrap_or_else(|| vec![0.0; len])
    };
    // The gradients in the fast path's flat layout (no copy of the weights themselves).
    let mlp = |net| MlpParams::gradients_of(&grads, net);
    let actor = mlp(&model.actor);
    let critic = mlp(&model.critic);
    let cost_critic = model.cost_critic.as_ref().map(mlp);
    let log_std = read1(model.log_std.id, mb.act_dim);
    LossGrads {
        policy_loss,
        value_loss,
        entropy,
        total,
        approx_kl,
        clip_fraction,
        actor,
        critic,
        log_std,
        cost_value_loss,
        cost_critic,
        forward,
        backward: t1.elapsed(),
    }
}

/// Per-minibatch advantage normalisation: `(A − mean) / (sd + 1e-8)` with the sample
/// standard deviation (CleanRL; a single row is left as it is).
pub fn normalize_advantages(adv: &mut [f32]) {
    let m = adv.len();
    if m < 2 {
        return;
    }
    let mean = adv.iter().map(|&x| x as f64).sum::<f64>() / m as f64;
    let var = adv.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / (m - 1) as f64;
    let sd = var.sqrt() + 1e-8;
    adv.iter_mut()
        .for_each(|x| *x = ((*x as f64 - mean) / sd) as f32);
}

/// Clips the gradients to a global L2 norm of `max_norm` over all parameters together
/// (PyTorch's `clip_grad_norm_`; burn's built-in clipping is per tensor). Returns the norm
/// before clipping.
pub fn clip_global_norm(g: &mut LossGrads, max_norm: f64) -> f64 {
    let norm = g.norm();
    let factor = max_norm / (norm + 1e-6);
    if factor < 1.0 {
        g.scale(factor as f32);
    }
    norm
}
