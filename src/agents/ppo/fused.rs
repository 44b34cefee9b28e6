//! The PPO minibatch loss (paper §3.5, eqs. 15–18) and its gradient, derived by hand for the
//! fixed network shape: two 3-layer tanh MLPs (actor mean, critic) and a state-independent
//! log-std. One pass over the rows computes both networks' forward, the loss terms and
//! every parameter's gradient, with matrix products on `gemm` (the crate burn-flex runs its
//! matmuls on) and no tensor allocation per operation.
//!
//! The same function as [`crate::agents::ppo::update::losses`], which is written with burn's
//! tensor ops and autodiff; a test checks the two gradients against each other. The rows are
//! always split into the same [`CHUNKS`] and the chunk gradients summed in a fixed order, so
//! the result does not depend on how many threads computed the chunks.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use burn::prelude::*;
use multiversion::multiversion;

use crate::agents::ppo::gaussian::LN_SQRT_2PI;
use crate::agents::ppo::network::{Mlp, fast_tanh};
use crate::agents::ppo::team::Team;

/// Row chunks of a minibatch (computed in parallel when there are threads for them).
pub const CHUNKS: usize = 4;

/// The weights of one 3-layer MLP, row-major `[d_in][d_out]` as burn's `Linear` keeps them.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpParams {
    /// `[d_in, hidden, hidden, d_out]`.
    pub dims: [usize; 4],
    /// Layer weights.
    pub w: [Vec<f32>; 3],
    /// Layer biases.
    pub b: [Vec<f32>; 3],
}

impl MlpParams {
    /// The current weights of a burn [`Mlp`].
    pub fn from_module(m: &Mlp) -> Self {
        let layers = [&m.l1, &m.l2, &m.l3];
        let read = |d: TensorData| d.try_into_vec::<f32>().expect("f32 parameters");
        let dims = [
            layers[0].weight.val().dims()[0],
            layers[0].weight.val().dims()[1],
            layers[1].weight.val().dims()[1],
            layers[2].weight.val().dims()[1],
        ];
        MlpParams {
            dims,
            w: layers.map(|l| read(l.weight.val().into_data())),
            b: layers.map(|l| read(l.bias.as_ref().expect("biased layers").val().into_data())),
        }
    }

    /// Zeros of the given shape (gradient accumulators).
    pub fn zeros(dims: [usize; 4]) -> Self {
        MlpParams {
            dims,
            w: std::array::from_fn(|l| vec![0.0; dims[l] * dims[l + 1]]),
            b: std::array::from_fn(|l| vec![0.0; dims[l + 1]]),
        }
    }

    fn add(&mut self, other: &MlpParams) {
        for (a, b) in self
            .w
            .iter_mut()
            .chain(self.b.iter_mut())
            .zip(other.w.iter().chain(other.b.iter()))
        {
            a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
        }
    }

    /// Every value, for norms and scaling.
    pub fn values_mut(&mut self) -> impl Iterator<Item = &mut f32> {
        self.w
            .iter_mut()
            .chain(self.b.iter_mut())
            .flat_map(|v| v.iter_mut())
    }

    /// Every value.
    pub fn values(&self) -> impl Iterator<Item = &f32> {
        self.w.iter().chain(self.b.iter()).flat_map(|v| v.iter())
    }
}

/// The minibatch and the loss's coefficients.
pub struct MinibatchData<'a> {
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// Normalised observations, `m × obs_dim`.
    pub obs: &'a [f32],
    /// Raw sampled actions, `m × act_dim`.
    pub actions: &'a [f32],
    /// Log-probabilities under the rollout policy.
    pub old_log_probs: &'a [f32],
    /// Advantages, already normalised if the schedule says so.
    pub advantages: &'a [f32],
    /// GAE returns.
    pub returns: &'a [f32],
    /// Values under the rollout critic.
    pub old_values: &'a [f32],
    /// Surrogate (and value) clipping ε.
    pub clip_coef: f32,
    /// Clip the value update.
    pub clip_vloss: bool,
    /// Entropy bonus β.
    pub ent_coef: f32,
    /// Value-loss coefficient.
    pub vf_coef: f32,
}

/// Loss terms and gradients of one minibatch.
#[derive(Debug, Clone)]
pub struct LossGrads {
    /// Clipped surrogate loss (mean over rows).
    pub policy_loss: f64,
    /// Value loss (½ · mean squared error, clipped if enabled).
    pub value_loss: f64,
    /// Gaussian entropy.
    pub entropy: f64,
    /// The total `policy − β·entropy + c_v·value`.
    pub total: f64,
    /// k3 estimate of KL(old‖new).
    pub approx_kl: f64,
    /// Share of rows whose ratio left [1 − ε, 1 + ε].
    pub clip_fraction: f64,
    /// d total / d actor parameters.
    pub actor: MlpParams,
    /// d total / d critic parameters.
    pub critic: MlpParams,
    /// d total / d log-std.
    pub log_std: Vec<f32>,
    /// Time spent in forward passes and loss terms.
    pub forward: Duration,
    /// Time spent in backward passes.
    pub backward: Duration,
}

impl LossGrads {
    /// Global L2 norm over every gradient.
    pub fn norm(&self) -> f64 {
        let sq =
            |it: &mut dyn Iterator<Item = &f32>| it.map(|&g| (g as f64) * (g as f64)).sum::<f64>();
        (sq(&mut self.actor.values())
            + sq(&mut self.critic.values())
            + sq(&mut self.log_std.iter()))
        .sqrt()
    }

    /// Multiplies every gradient by `f`.
    pub fn scale(&mut self, f: f32) {
        self.actor.values_mut().for_each(|g| *g *= f);
        self.critic.values_mut().for_each(|g| *g *= f);
        self.log_std.iter_mut().for_each(|g| *g *= f);
    }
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

/// A row-major matrix (`rows × cols` as stored), read as it is or transposed.
#[derive(Clone, Copy)]
struct View<'a> {
    data: &'a [f32],
    rows: usize,
    cols: usize,
    transposed: bool,
}

impl<'a> View<'a> {
    /// `data` as a `rows × cols` matrix.
    fn n(data: &'a [f32], rows: usize, cols: usize) -> Self {
        View {
            data,
            rows,
            cols,
            transposed: false,
        }
    }
    /// The transpose of `data` stored as `rows × cols`.
    fn t(data: &'a [f32], rows: usize, cols: usize) -> Self {
        View {
            data,
            rows,
            cols,
            transposed: true,
        }
    }
    /// (rows, columns) as read.
    fn shape(&self) -> (usize, usize) {
        if self.transposed {
            (self.cols, self.rows)
        } else {
            (self.rows, self.cols)
        }
    }
    /// (column stride, row stride) as read, in elements.
    fn strides(&self) -> (isize, isize) {
        if self.transposed {
            (self.cols as isize, 1)
        } else {
            (1, self.cols as isize)
        }
    }
}

/// `c = a · b`, or `c += a · b` when `acc`; `c` is row-major `m × n`.
fn matmul(a: View<'_>, b: View<'_>, c: &mut [f32], acc: bool) {
    let ((m, k), (k2, n)) = (a.shape(), b.shape());
    assert!(
        k == k2
            && a.data.len() >= a.rows * a.cols
            && b.data.len() >= b.rows * b.cols
            && c.len() >= m * n,
        "matrix shapes"
    );
    let ((a_cs, a_rs), (b_cs, b_rs)) = (a.strides(), b.strides());
    // SAFETY: the assertion above keeps every element gemm reads or writes inside the
    // slices, at the strides `View` gives.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            acc,
            a.data.as_ptr(),
            a_cs,
            a_rs,
            b.data.as_ptr(),
            b_cs,
            b_rs,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// `rows` copies of a bias, one per row (the start of a layer's output).
fn bias_rows(b: &[f32], rows: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(rows * b.len());
    for _ in 0..rows {
        out.extend_from_slice(b);
    }
    out
}

#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl",
    "x86_64+avx2+fma",
    "x86_64+sse4.1"
))]
fn tanh_in_place(x: &mut [f32]) {
    for v in x.iter_mut() {
        *v = fast_tanh(*v);
    }
}

/// `g ← g ⊙ (1 − h²)`: through tanh, given its output `h`.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl",
    "x86_64+avx2+fma",
    "x86_64+sse4.1"
))]
fn tanh_backward(g: &mut [f32], h: &[f32]) {
    for (g, h) in g.iter_mut().zip(h) {
        *g *= 1.0 - h * h;
    }
}

/// Column sums of a `rows × n` matrix into `out`.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl",
    "x86_64+avx2+fma",
    "x86_64+sse4.1"
))]
fn col_sums(g: &[f32], n: usize, out: &mut [f32]) {
    out.fill(0.0);
    for row in g.chunks_exact(n) {
        for (o, v) in out.iter_mut().zip(row) {
            *o += v;
        }
    }
}

/// Activations of one MLP over a chunk, kept for the backward pass.
struct Activations {
    h1: Vec<f32>,
    h2: Vec<f32>,
    out: Vec<f32>,
}

fn forward(p: &MlpParams, x: &[f32], rows: usize) -> Activations {
    let [d, h, h2d, o] = p.dims;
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

/// The MLP's outputs for `rows` rows of `x` (`rows × d_out`): the rollout's batched
/// policy and value passes.
pub fn forward_rows(p: &MlpParams, x: &[f32], rows: usize) -> Vec<f32> {
    forward(p, x, rows).out
}

/// Gradients of an MLP's parameters from the gradient `g_out` of its output.
fn backward(p: &MlpParams, x: &[f32], rows: usize, act: &Activations, g_out: &[f32]) -> MlpParams {
    let [d, h, h2d, o] = p.dims;
    let mut g = MlpParams::zeros(p.dims);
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
        actor: MlpParams::zeros(actor.dims),
        critic: MlpParams::zeros(critic.dims),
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
