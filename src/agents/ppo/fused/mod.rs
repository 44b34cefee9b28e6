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
use crate::agents::ppo::gaussian::LN_SQRT_2PI;

use crate::agents::ppo::team::Team;

mod kernels;
mod params;

use kernels::{View, bias_rows, col_sums, matmul, tanh_backward, tanh_in_place};
pub use params::{LossGrads, MinibatchData, MlpParams, Params};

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
    kl_sum: f64,
    clipped: usize,
    actor: MlpParams,
    critic: MlpParams,
    log_std: Vec<f32>,
    forward: Duration,
    backward: Duration,
}

/// Activations of one MLP over a chunk, kept for the backward pass.
struct Activations {
    h1: Vec<f32>,
    h2: Vec<f32>,
    out: Vec<f32>,
}

fn forward(p: &MlpParams, x: &[f32], rows: usize) -> Activations {
    let [d, h, h2d, o] = p.dims[..] else {
        unreachable!("the fast path trains two hidden layers")
    };
    let mut h1 = bias_rows(&p.b[0], rows);
    matmul(View::n(x, rows, d), View::n(&p.w[0], d, h), &mut h1, true);
    tanh_in_place(&mut h1);
    let mut h2 = bias_rows(&p.b[1], rows);
    matmul(
        View::n(&h1, rows, h),
        View::n(&p.w[1], h, h2d),
        &mut h2,
        true,
    );
    tanh_in_place(&mut h2);
    let mut out = bias_rows(&p.b[2], rows);
    matmul(
        View::n(&h2, rows, h2d),
        View::n(&p.w[2], h2d, o),
        &mut out,
        true,
    );
    Activations { h1, h2, out }
}

/// The MLP's outputs for `rows` rows of `x` (`rows × d_out`), any depth: the rollout's
/// batched policy and value passes. Layer by layer the same operations as the fast path's
/// forward pass, so for its shape the same bits.
pub fn forward_rows(p: &MlpParams, activation: Activation, x: &[f32], rows: usize) -> Vec<f32> {
    let layers = p.w.len();
    let mut h = x.to_vec();
    for k in 0..layers {
        let (d_in, d_out) = (p.dims[k], p.dims[k + 1]);
        let mut next = bias_rows(&p.b[k], rows);
        matmul(
            View::n(&h, rows, d_in),
            View::n(&p.w[k], d_in, d_out),
            &mut next,
            true,
        );
        if k + 1 < layers {
            match activation {
                Activation::Tanh => tanh_in_place(&mut next),
                Activation::Relu => next.iter_mut().for_each(|v| *v = v.max(0.0)),
            }
        }
        h = next;
    }
    h
}

/// Gradients of an MLP's parameters from the gradient `g_out` of its output.
fn backward(p: &MlpParams, x: &[f32], rows: usize, act: &Activations, g_out: &[f32]) -> MlpParams {
    let [d, h, h2d, o] = p.dims[..] else {
        unreachable!("the fast path trains two hidden layers")
    };
    let mut g = MlpParams::zeros(&p.dims);
    matmul(
        View::t(&act.h2, rows, h2d),
        View::n(g_out, rows, o),
        &mut g.w[2],
        false,
    );
    col_sums(g_out, o, &mut g.b[2]);
    let mut g_h2 = vec![0.0; rows * h2d];
    matmul(
        View::n(g_out, rows, o),
        View::t(&p.w[2], h2d, o),
        &mut g_h2,
        false,
    );
    tanh_backward(&mut g_h2, &act.h2);
    matmul(
        View::t(&act.h1, rows, h),
        View::n(&g_h2, rows, h2d),
        &mut g.w[1],
        false,
    );
    col_sums(&g_h2, h2d, &mut g.b[1]);
    let mut g_h1 = vec![0.0; rows * h];
    matmul(
        View::n(&g_h2, rows, h2d),
        View::t(&p.w[1], h, h2d),
        &mut g_h1,
        false,
    );
    tanh_backward(&mut g_h1, &act.h1);
    matmul(
        View::t(x, rows, d),
        View::n(&g_h1, rows, h),
        &mut g.w[0],
        false,
    );
    col_sums(&g_h1, h, &mut g.b[0]);
    g
}

/// One chunk `[r0, r1)` of the minibatch: forward, loss terms, backward. Gradients are of
/// the minibatch means (scaled by `1 / m`), so chunk gradients add up.
fn chunk(
    actor: &MlpParams,
    critic: &MlpParams,
    log_std: &[f32],
    mb: &MinibatchData<'_>,
    m: usize,
    r0: usize,
    r1: usize,
) -> ChunkOut {
    let t0 = Instant::now();
    let (d, a) = (mb.obs_dim, mb.act_dim);
    let rows = r1 - r0;
    let x = &mb.obs[r0 * d..r1 * d];
    let act_a = forward(actor, x, rows);
    let act_c = forward(critic, x, rows);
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
        let (v, ret) = (act_c.out[i], mb.returns[gi]);
        let unclipped = (v - ret) * (v - ret);
        if mb.clip_vloss {
            let old = mb.old_values[gi];
            let vc = old + (v - old).clamp(-eps, eps);
            let clipped_sq = (vc - ret) * (vc - ret);
            value_sum += 0.5 * unclipped.max(clipped_sq) as f64;
            // Where the clipped branch wins, the clip is active and the gradient is zero.
            g_v[i] = if unclipped >= clipped_sq {
                mb.vf_coef * inv_m * (v - ret)
            } else {
                0.0
            };
        } else {
            value_sum += 0.5 * unclipped as f64;
            g_v[i] = mb.vf_coef * inv_m * (v - ret);
        }
    }
    let t1 = Instant::now();
    let actor_g = backward(actor, x, rows, &act_a, &g_mu);
    let critic_g = backward(critic, x, rows, &act_c, &g_v);
    ChunkOut {
        policy_sum,
        value_sum,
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
    let m = mb.old_log_probs.len();
    let n_chunks = CHUNKS.min(m).max(1);
    let compute = |c: usize| {
        chunk(
            actor,
            critic,
            log_std,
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
        forward: Duration::ZERO,
        backward: Duration::ZERO,
    };
    let (mut ps, mut vs, mut kl, mut clipped) = (0.0, 0.0, 0.0, 0usize);
    for o in &outs {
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
    total.total = total.policy_loss - mb.ent_coef as f64 * total.entropy
        + mb.vf_coef as f64 * total.value_loss;
    total
}
