//! The PPO minibatch loss (paper §3.5, eqs. 15–18) and its gradient, derived by hand for the
//! paper's network shape: actor mean and critic, each two tanh hidden layers (of any width),
//! and a state-independent log-std ([`covers`] says which shapes; any other trains through
//! burn's autodiff, `update.rs`). One pass over the rows computes both networks' forward, the loss terms and
//! every parameter's gradient, with fixed-order matrix products (the same bits on every CPU)
//! and no tensor allocation per operation.
//!
//! The same function as [`crate::agents::ppo::update::losses`], which is written with burn's
//! tensor ops and autodiff; a test checks the two gradients against each other. The rows are
//! always split into the same [`CHUNKS`] and the chunk gradients summed in a fixed order, so
//! the result does not depend on how many threads computed the chunks.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use crate::agents::network::Activation;
use crate::agents::nn::flat::{self, MlpParams, Trace};
use crate::agents::nn::team::Team;
use crate::agents::ppo::gaussian::LN_SQRT_2PI;

mod params;

pub use params::{CostTargets, LossGrads, MinibatchData, Params};

/// Row chunks of a minibatch (computed in parallel when there are threads for them).
pub const CHUNKS: usize = 4;

/// Whether the hand-derived gradient covers `shapes`: each network two tanh hidden layers.
pub fn covers(shapes: &crate::agents::network::Networks) -> bool {
    [&shapes.actor, &shapes.critic]
        .iter()
        .all(|m| m.hidden.len() == 2 && m.activation == crate::agents::network::Activation::Tanh)
}

/// What one chunk contributes: sums of the loss terms over its rows, gradient sums.
struct ChunkOut {
    policy_sum: f64,
    value_sum: f64,
    cost_value_sum: f64,
    cost_critic: Option<MlpParams>,
    kl_sum: f64,
    clipped: usize,
    actor: MlpParams,
    critic: MlpParams,
    log_std: Vec<f32>,
    forward: Duration,
    backward: Duration,
}

/// The gradients of a tanh MLP's parameters from the gradient `g_out` of its output.
fn param_grads(p: &MlpParams, x: &[f32], rows: usize, trace: &Trace, g_out: &[f32]) -> MlpParams {
    let mut g = MlpParams::zeros(&p.dims);
    flat::backward(
        p,
        Activation::Tanh,
        x,
        rows,
        trace,
        g_out,
        Some(&mut g),
        None,
    );
    g
}

/// `½·max((v − R)², (v_old + clip(v − v_old, ±ε) − R)²)` (or the unclipped half square) and
/// its gradient `c_v/m·(v − R)` (0 where the clipped branch wins: the clip is active there).
fn value_term(v: f32, ret: f32, old: f32, mb: &MinibatchData<'_>, inv_m: f32) -> (f64, f32) {
    let eps = mb.clip_coef;
    let unclipped = (v - ret) * (v - ret);
    if mb.clip_vloss {
        let vc = old + (v - old).clamp(-eps, eps);
        let clipped_sq = (vc - ret) * (vc - ret);
        let g = if unclipped >= clipped_sq {
            mb.vf_coef * inv_m * (v - ret)
        } else {
            0.0
        };
        (0.5 * unclipped.max(clipped_sq) as f64, g)
    } else {
        (0.5 * unclipped as f64, mb.vf_coef * inv_m * (v - ret))
    }
}

/// One chunk `[r0, r1)` of the minibatch: forward, loss terms, backward. Gradients are of
/// the minibatch means (scaled by `1 / m`), so chunk gradients add up.
#[allow(clippy::too_many_arguments)]
fn chunk(
    actor: &MlpParams,
    critic: &MlpParams,
    log_std: &[f32],
    cost_critic: Option<&MlpParams>,
    mb: &MinibatchData<'_>,
    m: usize,
    r0: usize,
    r1: usize,
) -> ChunkOut {
    let t0 = Instant::now();
    let (d, a) = (mb.obs_dim, mb.act_dim);
    let rows = r1 - r0;
    let x = &mb.obs[r0 * d..r1 * d];
    // The critic's rows: the observations, or MAPPO's own input.
    let xc = match mb.critic_obs {
        Some((c, w)) => &c[r0 * w..r1 * w],
        None => x,
    };
    let act_a = flat::forward_trace(actor, Activation::Tanh, x, rows);
    let act_c = flat::forward_trace(critic, Activation::Tanh, xc, rows);
    let inv_m = 1.0 / m as f32;
    let eps = mb.clip_coef;
    let sigma: Vec<f32> = log_std.iter().map(|l| l.exp()).collect();
    let log_norm = LN_SQRT_2PI as f32 * a as f32 + log_std.iter().sum::<f32>();
    let mut g_mu = vec![0.0f32; rows * a];
    let mut g_v = vec![0.0f32; rows];
    let mut g_log_std = vec![0.0f32; a];
    let (mut policy_sum, mut value_sum, mut kl_sum, mut clipped) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for i in 0..rows {
        let gi = r0 + i;
        // log N(a; μ, σ²) = Σ −½((a − μ)/σ)² − log σ − ln √(2π).
        let mut logp = -log_norm;
        for (k, s) in sigma.iter().enumerate() {
            let z = (mb.actions[gi * a + k] - act_a.out[i * a + k]) / s;
            logp -= 0.5 * z * z;
        }
        let log_ratio = logp - mb.old_log_probs[gi];
        let ratio = log_ratio.exp();
        let adv = mb.advantages[gi];
        let p1 = -adv * ratio;
        let p2 = -adv * ratio.clamp(1.0 - eps, 1.0 + eps);
        policy_sum += p1.max(p2) as f64;
        kl_sum += ((ratio - 1.0) - log_ratio) as f64;
        clipped += ((ratio - 1.0).abs() > eps) as usize;
        // d/d ratio of the mean surrogate: the unclipped branch carries the gradient.
        let g_ratio = if p1 >= p2 { -adv * inv_m } else { 0.0 };
        let g_logp = g_ratio * ratio;
        for k in 0..a {
            let z = (mb.actions[gi * a + k] - act_a.out[i * a + k]) / sigma[k];
            g_mu[i * a + k] = g_logp * z / sigma[k];
            g_log_std[k] += g_logp * (z * z - 1.0);
        }
        let (value, g) = value_term(act_c.out[i], mb.returns[gi], mb.old_values[gi], mb, inv_m);
        value_sum += value;
        g_v[i] = g;
    }
    // The cost critic (PPO-Lagrangian): the same value loss on the cost returns.
    let mut cost_value_sum = 0.0f64;
    let cost_trace = cost_critic.map(|cc| flat::forward_trace(cc, Activation::Tanh, xc, rows));
    let mut g_c = vec![0.0f32; rows];
    if let (Some(t), Some(tr)) = (&mb.cost, &cost_trace) {
        for (i, gc) in g_c.iter_mut().enumerate() {
            let gi = r0 + i;
            let (value, g) = value_term(tr.out[i], t.returns[gi], t.old_values[gi], mb, inv_m);
            cost_value_sum += value;
            *gc = g;
        }
    }
    let t1 = Instant::now();
    let actor_g = param_grads(actor, x, rows, &act_a, &g_mu);
    let critic_g = param_grads(critic, xc, rows, &act_c, &g_v);
    let cost_g = cost_critic
        .zip(cost_trace.as_ref())
        .map(|(cc, tr)| param_grads(cc, xc, rows, tr, &g_c));
    ChunkOut {
        policy_sum,
        value_sum,
        cost_value_sum,
        cost_critic: cost_g,
        kl_sum,
        clipped,
        actor: actor_g,
        critic: critic_g,
        log_std: g_log_std,
        forward: t1 - t0,
        backward: t1.elapsed(),
    }
}

/// Loss and gradients of one minibatch of `m` rows, its [`CHUNKS`] row chunks shared out
/// over the `team` (each participant a contiguous range of chunks). The result is the same
/// for every team size.
pub fn loss_and_grads(
    actor: &MlpParams,
    critic: &MlpParams,
    log_std: &[f32],
    mb: &MinibatchData<'_>,
    team: &Team,
) -> LossGrads {
    loss_and_grads_with_cost(actor, critic, log_std, None, mb, team)
}

/// [`loss_and_grads`] with PPO-Lagrangian's cost critic, trained on `mb.cost`.
pub fn loss_and_grads_with_cost(
    actor: &MlpParams,
    critic: &MlpParams,
    log_std: &[f32],
    cost_critic: Option<&MlpParams>,
    mb: &MinibatchData<'_>,
    team: &Team,
) -> LossGrads {
    let m = mb.old_log_probs.len();
    let n_chunks = CHUNKS.min(m).max(1);
    let compute = |c: usize| {
        chunk(
            actor,
            critic,
            log_std,
            cost_critic,
            mb,
            m,
            c * m / n_chunks,
            (c + 1) * m / n_chunks,
        )
    };
    let size = team.size().min(n_chunks);
    let slots: Vec<Mutex<Option<ChunkOut>>> = (0..n_chunks).map(|_| Mutex::new(None)).collect();
    team.run(&|t| {
        if t < size {
            let (c0, c1) = (t * n_chunks / size, (t + 1) * n_chunks / size);
            for (c, slot) in slots.iter().enumerate().take(c1).skip(c0) {
                *slot.lock().expect("chunk slot") = Some(compute(c));
            }
        }
    });
    let outs: Vec<ChunkOut> = slots
        .into_iter()
        .map(|s| {
            s.into_inner()
                .expect("chunk slot")
                .expect("every chunk computed")
        })
        .collect();
    let a = mb.act_dim;
    let mut total = LossGrads {
        policy_loss: 0.0,
        value_loss: 0.0,
        entropy: log_std.iter().map(|&l| l as f64).sum::<f64>() + (0.5 + LN_SQRT_2PI) * a as f64,
        total: 0.0,
        approx_kl: 0.0,
        clip_fraction: 0.0,
        actor: MlpParams::zeros(&actor.dims),
        critic: MlpParams::zeros(&critic.dims),
        // The entropy bonus: d(−β·H)/d log σ_k = −β.
        log_std: vec![-mb.ent_coef; a],
        cost_value_loss: 0.0,
        cost_critic: cost_critic.map(|c| MlpParams::zeros(&c.dims)),
        forward: Duration::ZERO,
        backward: Duration::ZERO,
    };
    let (mut ps, mut vs, mut kl, mut clipped, mut cvs) = (0.0, 0.0, 0.0, 0usize, 0.0);
    for o in &outs {
        cvs += o.cost_value_sum;
        if let (Some(t), Some(g)) = (&mut total.cost_critic, &o.cost_critic) {
            t.add(g);
        }
        ps += o.policy_sum;
        vs += o.value_sum;
        kl += o.kl_sum;
        clipped += o.clipped;
        total.actor.add(&o.actor);
        total.critic.add(&o.critic);
        total
            .log_std
            .iter_mut()
            .zip(&o.log_std)
            .for_each(|(t, g)| *t += g);
        total.forward += o.forward;
        total.backward += o.backward;
    }
    let mf = m as f64;
    total.policy_loss = ps / mf;
    total.value_loss = vs / mf;
    total.approx_kl = kl / mf;
    total.clip_fraction = clipped as f64 / mf;
    total.cost_value_loss = cvs / mf;
    total.total = total.policy_loss - mb.ent_coef as f64 * total.entropy
        + mb.vf_coef as f64 * total.value_loss;
    if total.cost_critic.is_some() {
        total.total += mb.vf_coef as f64 * total.cost_value_loss;
    }
    total
}
