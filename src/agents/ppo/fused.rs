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

use burn::prelude::*;
use multiversion::multiversion;

use crate::agents::network::Activation;
use crate::agents::ppo::gaussian::LN_SQRT_2PI;
use crate::agents::ppo::network::{ActorCritic, Mlp, fast_tanh};
use crate::agents::ppo::team::Team;

/// Row chunks of a minibatch (computed in parallel when there are threads for them).
pub const CHUNKS: usize = 4;

/// Whether the hand-derived gradient covers `shapes`: each network two tanh hidden layers.
pub fn covers(shapes: &crate::agents::network::Networks) -> bool {
    [&shapes.actor, &shapes.critic]
        .iter()
        .all(|m| m.hidden.len() == 2 && m.activation == crate::agents::network::Activation::Tanh)
}

/// The weights of one MLP as flat buffers, row-major `[d_in][d_out]` as burn's `Linear`
/// keeps them, layer by layer from the input side.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpParams {
    /// Widths: input, each hidden layer, output.
    pub dims: Vec<usize>,
    /// Layer weights.
    pub w: Vec<Vec<f32>>,
    /// Layer biases.
    pub b: Vec<Vec<f32>>,
}

impl MlpParams {
    /// The current weights of a burn [`Mlp`].
    pub fn from_module(m: &Mlp) -> Self {
        let read = |d: TensorData| d.try_into_vec::<f32>().expect("f32 parameters");
        let dims = std::iter::once(m.layers[0].weight.val().dims()[0])
            .chain(m.layers.iter().map(|l| l.weight.val().dims()[1]))
            .collect();
        MlpParams {
            dims,
            w: m.layers
                .iter()
                .map(|l| read(l.weight.val().into_data()))
                .collect(),
            b: m.layers
                .iter()
                .map(|l| read(l.bias.as_ref().expect("biased layers").val().into_data()))
                .collect(),
        }
    }

    /// Zeros of the given widths (gradient accumulators).
    pub fn zeros(dims: &[usize]) -> Self {
        MlpParams {
            dims: dims.to_vec(),
            w: dims.windows(2).map(|d| vec![0.0; d[0] * d[1]]).collect(),
            b: dims[1..].iter().map(|&d| vec![0.0; d]).collect(),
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

    /// The tensors layer by layer: weight, bias.
    pub fn tensors(&self) -> Vec<&[f32]> {
        self.w
            .iter()
            .zip(&self.b)
            .flat_map(|(w, b)| [w.as_slice(), b.as_slice()])
            .collect()
    }

    /// The tensors layer by layer, mutable.
    pub fn tensors_mut(&mut self) -> Vec<&mut [f32]> {
        self.w
            .iter_mut()
            .zip(self.b.iter_mut())
            .flat_map(|(w, b)| [w.as_mut_slice(), b.as_mut_slice()])
            .collect()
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

/// Every trained tensor of the actor-critic as flat buffers, in the fixed order of
/// [`ActorCritic::slots`]: the actor's layers (weight, bias), the critic's, the log-std.
/// The update steps these with [`crate::agents::ppo::adam::Adam`] and writes them back
/// into the burn model once per update.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    /// Actor (policy mean).
    pub actor: MlpParams,
    /// Critic (value).
    pub critic: MlpParams,
    /// State-independent log-std.
    pub log_std: Vec<f32>,
}

impl Params {
    /// The current weights of a burn [`ActorCritic`].
    pub fn from_model(m: &ActorCritic) -> Self {
        Params {
            actor: MlpParams::from_module(&m.actor),
            critic: MlpParams::from_module(&m.critic),
            log_std: m.log_std_values(),
        }
    }

    /// The tensors in [`ActorCritic::slots`] order.
    pub fn tensors(&self) -> Vec<&[f32]> {
        in_slot_order(&self.actor, &self.critic, &self.log_std)
    }

    /// The tensors in [`ActorCritic::slots`] order, mutable.
    pub fn tensors_mut(&mut self) -> Vec<&mut [f32]> {
        let mut out: Vec<&mut [f32]> = self.actor.tensors_mut().into_iter().collect();
        out.extend(self.critic.tensors_mut());
        out.push(&mut self.log_std);
        out
    }
}

/// Actor, critic and log-std tensors in [`ActorCritic::slots`] order: the order of
/// [`Params::tensors`] and [`LossGrads::tensors`].
fn in_slot_order<'a>(
    actor: &'a MlpParams,
    critic: &'a MlpParams,
    log_std: &'a [f32],
) -> Vec<&'a [f32]> {
    let mut out: Vec<&[f32]> = actor.tensors().into_iter().collect();
    out.extend(critic.tensors());
    out.push(log_std);
    out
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

    /// The gradients in [`Params::tensors`] order.
    pub fn tensors(&self) -> Vec<&[f32]> {
        in_slot_order(&self.actor, &self.critic, &self.log_std)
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
}

/// `c = a · b`, or `c += a · b` when `acc`; `c` is row-major `m × n`.
///
/// Every element is computed in one fixed order — its start value, then one fused
/// multiply-add per product over `k` ascending — by a loop compiled for the CPU's widest
/// SIMD ([`product`]). The vector width changes how many elements are computed at once,
/// never the operations on one element, and a fused multiply-add is exactly rounded
/// wherever it runs, so training is bit for bit the same on every CPU. (`gemm`, used
/// before, picks kernels and block sizes per instruction set and cache size whose sums run
/// in other orders: a run trained with its AVX-512 kernels did not retrain bit for bit on an
/// AVX2-only CPU.)
fn matmul(a: View<'_>, b: View<'_>, c: &mut [f32], acc: bool) {
    let ((m, k), (k2, n)) = (a.shape(), b.shape());
    assert!(
        k == k2
            && a.data.len() >= a.rows * a.cols
            && b.data.len() >= b.rows * b.cols
            && c.len() >= m * n,
        "matrix shapes"
    );
    let c = &mut c[..m * n];
    if !acc {
        c.fill(0.0);
    }
    // `b` row-major `k × n`: a transposed view is copied (it is a layer's weights, small).
    let copy;
    let b_rows: &[f32] = if b.transposed {
        let (rows, cols) = (b.rows, b.cols);
        let mut t = vec![0.0f32; rows * cols];
        for r in 0..rows {
            for (q, &v) in b.data[r * cols..(r + 1) * cols].iter().enumerate() {
                t[q * rows + r] = v;
            }
        }
        copy = t;
        &copy
    } else {
        &b.data[..k * n]
    };
    // Element (i, kk) of `a` as read is `a.data[i * a_row + kk * a_k]`.
    let (a_row, a_k) = if a.transposed { (1, m) } else { (k, 1) };
    product(&a.data[..m * k], a_row, a_k, b_rows, c, m, k, n);
}

/// Columns per register block of [`product`] (two AVX2 vectors, one AVX-512 vector).
const L: usize = 16;

/// `R` rows × [`L`] columns of `c` starting at row `i`, column `j`: `c += a · b` over the
/// whole `k` loop with the block in registers.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn block<const R: usize>(
    a: &[f32],
    a_row: usize,
    a_k: usize,
    b: &[f32],
    c: &mut [f32],
    i: usize,
    j: usize,
    k: usize,
    n: usize,
) {
    let mut acc = [[0.0f32; L]; R];
    for (r, row) in acc.iter_mut().enumerate() {
        let at = (i + r) * n + j;
        row.copy_from_slice(&c[at..at + L]);
    }
    // The same operations on every path; the paths only differ in how `a` is indexed, so
    // that the hot loops carry no per-element bounds checks.
    let step = |row: &mut [f32; L], x: f32, bk: &[f32; L]| {
        for l in 0..L {
            row[l] = x.mul_add(bk[l], row[l]);
        }
    };
    let b_at = |kk: usize| -> &[f32; L] {
        let off = kk * n + j;
        b[off..off + L].try_into().expect("L columns")
    };
    if a_k == 1 {
        // `a` row-major: R contiguous rows of length k.
        let rows: [&[f32]; R] = std::array::from_fn(|r| &a[(i + r) * a_row..][..k]);
        for kk in 0..k {
            let bk = b_at(kk);
            for (row, ar) in acc.iter_mut().zip(&rows) {
                step(row, ar[kk], bk);
            }
        }
    } else {
        // `a` read transposed (`a_row == 1`, the only other layout [`matmul`] passes): the R
        // values of step kk are contiguous.
        debug_assert_eq!(a_row, 1, "a row-major or transposed");
        for kk in 0..k {
            let bk = b_at(kk);
            let xs: &[f32; R] = a[kk * a_k + i..][..R].try_into().expect("R rows");
            for (row, &x) in acc.iter_mut().zip(xs) {
                step(row, x, bk);
            }
        }
    }
    for (r, row) in acc.iter().enumerate() {
        let at = (i + r) * n + j;
        c[at..at + L].copy_from_slice(row);
    }
}

/// The first `n - n % L` columns of [`product`]: blocks of `R` rows × [`L`] columns, then
/// single rows.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn full_columns<const R: usize>(
    a: &[f32],
    a_row: usize,
    a_k: usize,
    b: &[f32],
    c: &mut [f32],
    m: usize,
    k: usize,
    n: usize,
) {
    for j in (0..n - n % L).step_by(L) {
        let mut i = 0;
        while i + R <= m {
            block::<R>(a, a_row, a_k, b, c, i, j, k, n);
            i += R;
        }
        while i < m {
            block::<1>(a, a_row, a_k, b, c, i, j, k, n);
            i += 1;
        }
    }
}

/// [`product`] written with AVX2 intrinsics: the same fused multiply-adds in the same order
/// (`_mm256_fmadd_ps(x, b, c)` is `x.mul_add(b, c)` on 8 lanes), with each step's columns of
/// `b` loaded once into registers. Left to itself the compiler folds those loads into every
/// multiply-add instead — 18 loads per 12 multiply-adds, which made the loop load-bound on an
/// AMD EPYC. The last `n % 16` columns (a network's 1 or 2 outputs) run as blocks of 8
/// columns over zero-padded copies: lanes past `n` compute unused sums, and the used ones
/// get the same operations as every other element.
#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::L;
    use std::arch::x86_64::*;

    /// # Safety
    /// The CPU has AVX2 and FMA; `a`, `b`, `c` hold `m × k`, `k × n`, `m × n` elements and
    /// `(a_row, a_k)` is `(k, 1)` or `(1, m)`.
    #[target_feature(enable = "avx2,fma")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn product(
        a: &[f32],
        a_row: usize,
        a_k: usize,
        b: &[f32],
        c: &mut [f32],
        m: usize,
        k: usize,
        n: usize,
    ) {
        let full = n - n % L;
        // SAFETY: as the caller promises.
        unsafe { full_columns::<6>(a, a_row, a_k, b, c, m, k, n) };
        if full == n {
            return;
        }
        // The last columns, padded to 8 or 16.
        let w = n - full;
        let cols = if w <= 8 { 8 } else { 16 };
        let mut bp = vec![0.0f32; k * cols];
        for kk in 0..k {
            bp[kk * cols..kk * cols + w].copy_from_slice(&b[kk * n + full..kk * n + n]);
        }
        let mut cp = vec![0.0f32; m * cols];
        for i in 0..m {
            cp[i * cols..i * cols + w].copy_from_slice(&c[i * n + full..i * n + n]);
        }
        // SAFETY: the padded copies hold `k × cols` and `m × cols` elements.
        unsafe {
            if cols == 8 {
                rows::<12, 1>(a, a_row, a_k, &bp, &mut cp, m, k, cols, 0);
            } else {
                rows::<6, 2>(a, a_row, a_k, &bp, &mut cp, m, k, cols, 0);
            }
        }
        for i in 0..m {
            c[i * n + full..i * n + n].copy_from_slice(&cp[i * cols..i * cols + w]);
        }
    }

    /// Blocks of `R` rows × [`L`] columns over the first `n - n % L` columns, then single
    /// rows.
    ///
    /// # Safety
    /// As [`product`].
    #[target_feature(enable = "avx2,fma")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn full_columns<const R: usize>(
        a: &[f32],
        a_row: usize,
        a_k: usize,
        b: &[f32],
        c: &mut [f32],
        m: usize,
        k: usize,
        n: usize,
    ) {
        for j in (0..n - n % L).step_by(L) {
            // SAFETY: as the caller promises.
            unsafe { rows::<R, 2>(a, a_row, a_k, b, c, m, k, n, j) };
        }
    }

    /// Every row of the `8 V` columns from `j`: `R` rows at a time, then single rows.
    ///
    /// # Safety
    /// As [`product`], with columns `j..j + 8 V` inside `n`.
    #[target_feature(enable = "avx2,fma")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn rows<const R: usize, const V: usize>(
        a: &[f32],
        a_row: usize,
        a_k: usize,
        b: &[f32],
        c: &mut [f32],
        m: usize,
        k: usize,
        n: usize,
        j: usize,
    ) {
        let mut i = 0;
        while i + R <= m {
            // SAFETY: as the caller promises, rows i..i + R exist.
            unsafe { block::<R, V>(a, a_row, a_k, b, c, i, j, k, n) };
            i += R;
        }
        // The last rows as one block, not one by one: a single row's two multiply-add chains
        // wait on their own latency (64 = 10 × 6 + 4 rows of a layer's weights).
        while m - i >= 6 {
            // SAFETY: as above, rows i..i + 6 exist.
            unsafe { block::<6, V>(a, a_row, a_k, b, c, i, j, k, n) };
            i += 6;
        }
        // SAFETY: as above, rows i..m exist.
        unsafe {
            match m - i {
                0 => {}
                1 => block::<1, V>(a, a_row, a_k, b, c, i, j, k, n),
                2 => block::<2, V>(a, a_row, a_k, b, c, i, j, k, n),
                3 => block::<3, V>(a, a_row, a_k, b, c, i, j, k, n),
                4 => block::<4, V>(a, a_row, a_k, b, c, i, j, k, n),
                _ => block::<5, V>(a, a_row, a_k, b, c, i, j, k, n),
            }
        }
    }

    /// `R` rows × `8 V` columns of `c` from row `i`, column `j`, in registers over the whole
    /// `k` loop.
    ///
    /// # Safety
    /// As [`rows`], with rows `i..i + R` inside `m`.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    #[allow(clippy::too_many_arguments)]
    unsafe fn block<const R: usize, const V: usize>(
        a: &[f32],
        a_row: usize,
        a_k: usize,
        b: &[f32],
        c: &mut [f32],
        i: usize,
        j: usize,
        k: usize,
        n: usize,
    ) {
        let (a, b, c) = (a.as_ptr(), b.as_ptr(), c.as_mut_ptr());
        // SAFETY (whole body): every offset is below the lengths the caller promises.
        unsafe {
            let mut acc = [[_mm256_setzero_ps(); V]; R];
            for (r, row) in acc.iter_mut().enumerate() {
                let p = c.add((i + r) * n + j);
                for (v, x) in row.iter_mut().enumerate() {
                    *x = _mm256_loadu_ps(p.add(8 * v));
                }
            }
            for kk in 0..k {
                let bp = b.add(kk * n + j);
                let mut bv = [_mm256_setzero_ps(); V];
                for (v, x) in bv.iter_mut().enumerate() {
                    *x = _mm256_loadu_ps(bp.add(8 * v));
                }
                let ap = a.add(i * a_row + kk * a_k);
                for (r, row) in acc.iter_mut().enumerate() {
                    let x = _mm256_broadcast_ss(&*ap.add(r * a_row));
                    for (acc, &bv) in row.iter_mut().zip(&bv) {
                        *acc = _mm256_fmadd_ps(x, bv, *acc);
                    }
                }
            }
            for (r, row) in acc.iter().enumerate() {
                let p = c.add((i + r) * n + j);
                for (v, x) in row.iter().enumerate() {
                    _mm256_storeu_ps(p.add(8 * v), *x);
                }
            }
        }
    }
}

/// `c += a · b` with `b` row-major `k × n`, `a`'s element (i, kk) at `a[i * a_row + kk *
/// a_k]`: the AVX2 intrinsics ([`x86`]) where the CPU has AVX2 and FMA, else [`portable`].
/// Every element gets the same operations in the same order whichever path computes it.
/// (`bench train`, one update thread, `moving_stochastic`'s schedule, on a 2-vCPU AMD EPYC
/// with AVX2: 1.28–1.38 µs per sample per epoch with the intrinsics, 2.1–2.6 with the
/// portable loop, 1.5–2.3 with `gemm`, used before.) A CPU without FMA instructions gets
/// the same bits from the library's exactly rounded `fmaf`, slowly.
#[allow(clippy::too_many_arguments)]
fn product(
    a: &[f32],
    a_row: usize,
    a_k: usize,
    b: &[f32],
    c: &mut [f32],
    m: usize,
    k: usize,
    n: usize,
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        assert!(
            a.len() >= m * k
                && b.len() >= k * n
                && c.len() >= m * n
                && ((a_row, a_k) == (k, 1) || (a_row, a_k) == (1, m)),
            "product layout"
        );
        // SAFETY: the CPU has AVX2 and FMA (checked above), and with the layouts asserted
        // every index the blocks read or write is below the lengths asserted.
        unsafe { x86::product(a, a_row, a_k, b, c, m, k, n) };
        return;
    }
    portable(a, a_row, a_k, b, c, m, k, n);
}

/// [`product`] without intrinsics, compiled for the CPU's widest SIMD: blocks of 6 rows ×
/// [`L`] columns kept in registers over the whole `k` loop, then single rows; the last
/// `n % L` columns 16 rows at a time (independent sums).
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl",
    "x86_64+avx2+fma",
    "aarch64+neon"
))]
#[allow(clippy::too_many_arguments)]
fn portable(
    a: &[f32],
    a_row: usize,
    a_k: usize,
    b: &[f32],
    c: &mut [f32],
    m: usize,
    k: usize,
    n: usize,
) {
    const R: usize = 6;
    const Q: usize = 16;
    let full = n - n % L;
    full_columns::<R>(a, a_row, a_k, b, c, m, k, n);
    // The last n % L columns (a network's outputs): Q rows at a time, Q independent sums.
    for j in full..n {
        let mut i = 0;
        while i < m {
            let rows = (m - i).min(Q);
            let mut acc = [0.0f32; Q];
            for (r, s) in acc.iter_mut().enumerate().take(rows) {
                *s = c[(i + r) * n + j];
            }
            for kk in 0..k {
                let w = b[kk * n + j];
                for (r, s) in acc.iter_mut().enumerate().take(rows) {
                    *s = a[(i + r) * a_row + kk * a_k].mul_add(w, *s);
                }
            }
            for (r, s) in acc.iter().enumerate().take(rows) {
                c[(i + r) * n + j] = *s;
            }
            i += rows;
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference: each element from its start value, one fused multiply-add per product
    /// over `k` ascending.
    #[allow(clippy::too_many_arguments)]
    fn naive(
        a: &[f32],
        a_row: usize,
        a_k: usize,
        b: &[f32],
        c: &mut [f32],
        m: usize,
        k: usize,
        n: usize,
    ) {
        for i in 0..m {
            for j in 0..n {
                let mut s = c[i * n + j];
                for kk in 0..k {
                    s = a[i * a_row + kk * a_k].mul_add(b[kk * n + j], s);
                }
                c[i * n + j] = s;
            }
        }
    }

    /// Every path — the dispatching [`product`], the portable loops and, on x86-64 with AVX2
    /// and FMA, the intrinsics (a CPU runs only one of them through [`product`]) — gives the
    /// bits of the scalar loop, at block shapes, edges and the networks' own (26 inputs, 64
    /// hidden, 2 / 1 outputs).
    #[test]
    fn every_product_path_is_bit_for_bit_the_fixed_order_sum() {
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
        };
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for &(m, k, n) in &[
            (1, 1, 1),
            (4, 3, 16),
            (5, 26, 64),
            (7, 64, 2),
            (64, 512, 64),
            (26, 33, 17),
            (13, 70, 48),
            (26, 5, 64),
            (3, 26, 64),
            (64, 7, 64),
            (7, 64, 64),
            (64, 7, 1),
            (2, 64, 64),
            (64, 256, 64),
            (26, 256, 64),
            (7, 2, 16),
            (256, 64, 2),
            (256, 64, 1),
            (64, 256, 2),
            (25, 13, 30),
            (1, 5, 3),
        ] {
            for transposed in [false, true] {
                let a: Vec<f32> = (0..m * k).map(|_| next()).collect();
                let b: Vec<f32> = (0..k * n).map(|_| next()).collect();
                let c0: Vec<f32> = (0..m * n).map(|_| next()).collect();
                let (a_row, a_k) = if transposed { (1, m) } else { (k, 1) };
                let what = format!("{m}×{k}×{n}, transposed {transposed}");
                let mut reference = c0.clone();
                naive(&a, a_row, a_k, &b, &mut reference, m, k, n);
                let mut dispatched = c0.clone();
                product(&a, a_row, a_k, &b, &mut dispatched, m, k, n);
                assert_eq!(bits(&dispatched), bits(&reference), "{what}");
                let mut p = c0.clone();
                portable(&a, a_row, a_k, &b, &mut p, m, k, n);
                assert_eq!(bits(&p), bits(&reference), "portable {what}");
                #[cfg(target_arch = "x86_64")]
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    let mut simd = c0.clone();
                    // SAFETY: AVX2 and FMA checked; the slices have the layout's lengths.
                    unsafe { x86::product(&a, a_row, a_k, &b, &mut simd, m, k, n) };
                    assert_eq!(bits(&simd), bits(&reference), "AVX2 {what}");
                }
            }
        }
    }

    #[test]
    fn matmul_reads_transposed_views() {
        // a = [[1, 2], [3, 4]], b = [[5, 6], [7, 8]].
        let a = [1.0, 2.0, 3.0, 4.0];
        let b = [5.0, 6.0, 7.0, 8.0];
        let mut c = [0.0; 4];
        matmul(View::n(&a, 2, 2), View::n(&b, 2, 2), &mut c, false);
        assert_eq!(c, [19.0, 22.0, 43.0, 50.0]);
        matmul(View::t(&a, 2, 2), View::n(&b, 2, 2), &mut c, false);
        assert_eq!(c, [26.0, 30.0, 38.0, 44.0]);
        matmul(View::n(&a, 2, 2), View::t(&b, 2, 2), &mut c, false);
        assert_eq!(c, [17.0, 23.0, 39.0, 53.0]);
        let mut c = [1.0; 4];
        matmul(View::n(&a, 2, 2), View::n(&b, 2, 2), &mut c, true);
        assert_eq!(c, [20.0, 23.0, 44.0, 51.0]);
    }
}
