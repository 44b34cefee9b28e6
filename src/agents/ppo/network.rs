//! Separate actor and critic MLPs — the paper's two tanh layers of 64 units (§3.5) by
//! default, any depth, widths and activation through `[network]` — as a burn module for
//! training, and the same weights as a plain-Rust forward pass for rollouts, evaluation and
//! onboard use (no autodiff, no tensor allocation).

use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::prelude::*;
use multiversion::multiversion;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

use crate::agents::network::{Activation, MlpSpec, Networks};
use crate::agents::ppo::adam::Slot;
use crate::agents::ppo::fused::{MlpParams, Params};

/// An MLP: in → hidden layers (each followed by the activation) → out (no activation).
#[derive(Module, Debug)]
pub struct Mlp {
    /// The linear layers, input side first; the last one is the output head.
    pub layers: Vec<Linear>,
    /// The nonlinearity after each hidden layer.
    #[module(skip)]
    pub activation: Activation,
}

/// The layout of checkpoints up to format 4: exactly two hidden tanh layers, named
/// `l1`, `l2`, `l3` in the model record. Read, then moved into an [`Mlp`].
#[derive(Module, Debug)]
pub struct Mlp3 {
    /// Input → hidden.
    pub l1: Linear,
    /// Hidden → hidden.
    pub l2: Linear,
    /// Hidden → output.
    pub l3: Linear,
}

impl Mlp3 {
    /// Fresh layers of `in → hidden → hidden → out` (their values are replaced by a record).
    pub fn new(d_in: usize, hidden: usize, d_out: usize, device: &Device) -> Self {
        let mut rng = Pcg64Mcg::seed_from_u64(0);
        let g = std::f64::consts::SQRT_2;
        Mlp3 {
            l1: orthogonal_linear(d_in, hidden, g, &mut rng, device),
            l2: orthogonal_linear(hidden, hidden, g, &mut rng, device),
            l3: orthogonal_linear(hidden, d_out, 1.0, &mut rng, device),
        }
    }

    /// The same layers (ids kept) as a tanh [`Mlp`].
    pub fn into_mlp(self) -> Mlp {
        Mlp {
            layers: vec![self.l1, self.l2, self.l3],
            activation: Activation::Tanh,
        }
    }
}

/// A `[d_in, d_out]` weight with orthonormal rows or columns times `gain` (PyTorch's
/// `orthogonal_`: Gram–Schmidt on a Gaussian matrix, i.e. QR with a positive diagonal), drawn
/// from the trainer's own generator — not burn's process-wide one, so that two trainers in
/// one process (tests, compare) stay independent and reproducible.
pub fn orthogonal(d_in: usize, d_out: usize, gain: f64, rng: &mut Pcg64Mcg) -> Vec<f32> {
    // Orthonormalise the `k` longest-dimension vectors of length `n`.
    let (n, k) = if d_out >= d_in {
        (d_out, d_in)
    } else {
        (d_in, d_out)
    };
    let mut q: Vec<Vec<f64>> = Vec::with_capacity(k);
    while q.len() < k {
        let mut v: Vec<f64> = (0..n).map(|_| StandardNormal.sample(rng)).collect();
        for u in &q {
            let dot: f64 = v.iter().zip(u).map(|(a, b)| a * b).sum();
            v.iter_mut().zip(u).for_each(|(a, b)| *a -= dot * b);
        }
        let norm = v.iter().map(|a| a * a).sum::<f64>().sqrt();
        if norm > 1e-8 {
            v.iter_mut().for_each(|a| *a /= norm);
            q.push(v);
        }
    }
    let mut w = vec![0.0f32; d_in * d_out];
    for i in 0..d_in {
        for o in 0..d_out {
            // Vectors run along the longer dimension: rows of W when d_out ≥ d_in.
            let x = if d_out >= d_in { q[i][o] } else { q[o][i] };
            w[i * d_out + o] = (gain * x) as f32;
        }
    }
    w
}

fn orthogonal_linear(
    d_in: usize,
    d_out: usize,
    gain: f64,
    rng: &mut Pcg64Mcg,
    device: &Device,
) -> Linear {
    let w = orthogonal(d_in, d_out, gain, rng);
    Linear {
        weight: Param::from_tensor(Tensor::<2>::from_data(
            TensorData::new(w, [d_in, d_out]),
            device,
        )),
        bias: Some(Param::from_tensor(Tensor::<1>::zeros([d_out], device))),
    }
}

impl Mlp {
    /// Orthogonal init, layer by layer from the input side: gain √2 on the hidden layers,
    /// `head_gain` on the output layer (0.01 policy head, 1 value head), zero biases —
    /// Baselines' and CleanRL's scheme.
    pub fn new(
        d_in: usize,
        spec: &MlpSpec,
        d_out: usize,
        head_gain: f64,
        rng: &mut Pcg64Mcg,
        device: &Device,
    ) -> Self {
        let g = std::f64::consts::SQRT_2;
        let widths: Vec<usize> = std::iter::once(d_in)
            .chain(spec.hidden.iter().copied())
            .chain(std::iter::once(d_out))
            .collect();
        let last = widths.len() - 2;
        let layers = widths
            .windows(2)
            .enumerate()
            .map(|(k, w)| {
                let gain = if k == last { head_gain } else { g };
                orthogonal_linear(w[0], w[1], gain, rng, device)
            })
            .collect();
        Mlp {
            layers,
            activation: spec.activation,
        }
    }

    /// The MLP on a batch of rows.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len() - 1;
        let mut h = x;
        for (k, l) in self.layers.iter().enumerate() {
            h = l.forward(h);
            if k < last {
                h = match self.activation {
                    Activation::Tanh => tanh(h),
                    Activation::Relu => burn::tensor::activation::relu(h),
                };
            }
        }
        h
    }

    /// Its shape: hidden widths and activation.
    pub fn spec(&self) -> MlpSpec {
        MlpSpec {
            hidden: self.layers[..self.layers.len() - 1]
                .iter()
                .map(|l| l.weight.val().dims()[1])
                .collect(),
            activation: self.activation,
        }
    }
}

/// tanh(x) = 2·σ(2x) − 1. The same function as `Tensor::tanh`, but the flex backend computes
/// σ with a fast `exp` while its `tanh` calls libm's `tanhf` per element, which made tanh
/// two thirds of the training time (measured with perf, `workbench bench train`).
pub fn tanh(x: Tensor<2>) -> Tensor<2> {
    burn::tensor::activation::sigmoid(x.mul_scalar(2.0))
        .mul_scalar(2.0)
        .sub_scalar(1.0)
}

/// tanh for the plain forward pass: Eigen's rational approximation (degree 13/6 on
/// [−7.9, 7.9], clamped outside), accurate to a few ulp and vectorisable, unlike libm's
/// `tanhf`.
#[inline(always)]
pub fn fast_tanh(x: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    const A1: f32 = 4.893_524_6e-3;
    const A3: f32 = 6.372_619_3e-4;
    const A5: f32 = 1.485_722_4e-5;
    const A7: f32 = 5.122_297e-8;
    const A9: f32 = -8.604_672e-11;
    const A11: f32 = 2.000_188e-13;
    const A13: f32 = -2.760_768_5e-16;
    const B0: f32 = 4.893_525e-3;
    const B2: f32 = 2.268_434_6e-3;
    const B4: f32 = 1.185_347e-4;
    const B6: f32 = 1.198_258_4e-6;
    let x = x.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    let mut p = x2 * A13 + A11;
    p = x2 * p + A9;
    p = x2 * p + A7;
    p = x2 * p + A5;
    p = x2 * p + A3;
    p = x2 * p + A1;
    p *= x;
    let mut q = x2 * B6 + B4;
    q = x2 * q + B2;
    q = x2 * q + B0;
    p / q
}

/// The PPO networks: actor (Gaussian mean), state-independent log-std, critic.
#[derive(Module, Debug)]
pub struct ActorCritic {
    /// Observation → Gaussian mean.
    pub actor: Mlp,
    /// Observation → value.
    pub critic: Mlp,
    /// Log standard deviation per action component.
    pub log_std: Param<Tensor<1>>,
}

impl ActorCritic {
    /// Fresh networks of `shapes`, initialised from `seed` (the actor's layers first).
    pub fn new(
        obs_dim: usize,
        act_dim: usize,
        shapes: &Networks,
        log_std_init: f64,
        seed: u64,
        device: &Device,
    ) -> Self {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        ActorCritic {
            actor: Mlp::new(obs_dim, &shapes.actor, act_dim, 0.01, &mut rng, device),
            critic: Mlp::new(obs_dim, &shapes.critic, 1, 1.0, &mut rng, device),
            log_std: Param::from_tensor(Tensor::full([act_dim], log_std_init, device)),
        }
    }

    /// The paper's shape: two tanh layers of `hidden` units in each network.
    pub fn two_tanh(hidden: usize) -> Networks {
        Networks {
            actor: MlpSpec::uniform(2, hidden, Activation::Tanh),
            critic: MlpSpec::uniform(2, hidden, Activation::Tanh),
        }
    }

    /// Both networks' shapes.
    pub fn shapes(&self) -> Networks {
        Networks {
            actor: self.actor.spec(),
            critic: self.critic.spec(),
        }
    }

    /// The log-std's values.
    pub fn log_std_values(&self) -> Vec<f32> {
        self.log_std
            .val()
            .into_data()
            .try_into_vec::<f32>()
            .expect("f32 log-std")
    }

    /// Every trained tensor — id, shape, module path — in the order of [`Params`]: the
    /// actor's layers (weight, bias), the critic's, the log-std.
    pub fn slots(&self) -> Vec<Slot> {
        let mut out = Vec::new();
        for (net, m) in [("actor", &self.actor), ("critic", &self.critic)] {
            for (k, l) in m.layers.iter().enumerate() {
                let bias = l.bias.as_ref().expect("biased layers");
                out.push(Slot {
                    id: l.weight.id,
                    shape: l.weight.val().dims().to_vec(),
                    path: format!("{net}.layers.{k}.weight"),
                });
                out.push(Slot {
                    id: bias.id,
                    shape: bias.val().dims().to_vec(),
                    path: format!("{net}.layers.{k}.bias"),
                });
            }
        }
        out.push(Slot {
            id: self.log_std.id,
            shape: self.log_std.val().dims().to_vec(),
            path: "log_std".to_string(),
        });
        out
    }

    /// This model with the weights of `p`, each parameter keeping its id (so the optimizer
    /// state stays attached) and whether it requires a gradient.
    pub fn with_params(self, p: &Params) -> Self {
        fn set<const D: usize>(param: Param<Tensor<D>>, values: &[f32]) -> Param<Tensor<D>> {
            param.map(|old| {
                let fresh = Tensor::<D>::from_data(
                    TensorData::new(values.to_vec(), old.dims()),
                    &old.device(),
                );
                if old.is_require_grad() {
                    fresh.require_grad()
                } else {
                    fresh
                }
            })
        }
        fn set_mlp(m: Mlp, p: &MlpParams) -> Mlp {
            let layers = m
                .layers
                .into_iter()
                .enumerate()
                .map(|(k, l)| Linear {
                    weight: set(l.weight, &p.w[k]),
                    bias: l.bias.map(|b| set(b, &p.b[k])),
                })
                .collect();
            Mlp {
                layers,
                activation: m.activation,
            }
        }
        ActorCritic {
            actor: set_mlp(self.actor, &p.actor),
            critic: set_mlp(self.critic, &p.critic),
            log_std: set(self.log_std, &p.log_std),
        }
    }
}

/// One dense layer, weights row-major `[in][out]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Dense {
    /// Inputs.
    pub d_in: usize,
    /// Outputs.
    pub d_out: usize,
    /// Weights, `d_in × d_out`.
    pub w: Vec<f32>,
    /// Biases.
    pub b: Vec<f32>,
}

impl Dense {
    fn from_linear(l: &Linear) -> Self {
        let w = l.weight.val();
        let [d_in, d_out] = w.dims();
        let w = w.into_data().try_into_vec::<f32>().expect("f32 weights");
        let b = match &l.bias {
            Some(b) => b.val().into_data().try_into_vec::<f32>().expect("f32 bias"),
            None => vec![0.0; d_out],
        };
        Dense { d_in, d_out, w, b }
    }

    /// `out = x·W + b`, then the activation if any. The inner loop runs over the output
    /// units so that it vectorises.
    #[inline]
    fn forward(&self, x: &[f32], out: &mut [f32], activation: Option<Activation>) {
        dense_forward(&self.w, &self.b, x, out, activation);
    }
}

/// [`Dense::forward`] on the CPU's widest SIMD (runtime dispatch). The same operations in
/// the same order on every target (no fused multiply-add contraction), so the result is
/// bit for bit that of the scalar loop.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl",
    "x86_64+avx2+fma",
    "x86_64+sse4.1"
))]
fn dense_forward(w: &[f32], b: &[f32], x: &[f32], out: &mut [f32], activation: Option<Activation>) {
    // Blocks of output units whose sums stay in registers across the whole input (a 64-unit
    // layer: 8 AVX2 registers), then the rest one unit at a time. Every unit is its bias
    // plus xᵢ·wᵢ added for ascending i, whichever path computes it: the blocks change
    // speed (2× for the eval forward pass; the unblocked loop stored the sums after every
    // input), never a bit.
    let d_out = b.len();
    let mut c0 = 0;
    while d_out - c0 >= 64 {
        dense_block::<64>(w, b, x, out, c0);
        c0 += 64;
    }
    while d_out - c0 >= 16 {
        dense_block::<16>(w, b, x, out, c0);
        c0 += 16;
    }
    for c in c0..d_out {
        let mut o = b[c];
        for (i, &xi) in x.iter().enumerate() {
            o += xi * w[i * d_out + c];
        }
        out[c] = o;
    }
    match activation {
        Some(Activation::Tanh) => out.iter_mut().for_each(|o| *o = fast_tanh(*o)),
        Some(Activation::Relu) => out.iter_mut().for_each(|o| *o = o.max(0.0)),
        None => {}
    }
}

/// Output units `c0..c0 + N` of [`dense_forward`], their sums held in a local array.
#[inline(always)]
fn dense_block<const N: usize>(w: &[f32], b: &[f32], x: &[f32], out: &mut [f32], c0: usize) {
    let d_out = b.len();
    let mut acc = [0.0f32; N];
    acc.copy_from_slice(&b[c0..c0 + N]);
    for (i, &xi) in x.iter().enumerate() {
        let row: &[f32; N] = w[i * d_out + c0..][..N].try_into().expect("N weights");
        for k in 0..N {
            acc[k] += xi * row[k];
        }
    }
    out[c0..c0 + N].copy_from_slice(&acc);
}

/// Plain-Rust copy of an [`Mlp`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlainMlp {
    /// The layers, input side first; the last is the output head.
    pub layers: Vec<Dense>,
    /// The nonlinearity after each hidden layer.
    pub activation: Activation,
}

impl PlainMlp {
    /// Copies the weights of a burn [`Mlp`].
    pub fn from_module(m: &Mlp) -> Self {
        PlainMlp {
            layers: m.layers.iter().map(Dense::from_linear).collect(),
            activation: m.activation,
        }
    }

    /// Input width.
    pub fn d_in(&self) -> usize {
        self.layers[0].d_in
    }
    /// Output width.
    pub fn d_out(&self) -> usize {
        self.layers[self.layers.len() - 1].d_out
    }
    /// The widest hidden layer (the scratch a forward pass needs is twice this).
    pub fn widest(&self) -> usize {
        self.layers.iter().map(|l| l.d_out).max().unwrap_or(0)
    }

    /// Forward pass of one input; `scratch` holds two vectors of [`PlainMlp::widest`].
    pub fn forward(&self, x: &[f32], scratch: &mut [f32], out: &mut [f32]) {
        let w = self.widest();
        let (a, b) = scratch[..2 * w].split_at_mut(w);
        let last = self.layers.len() - 1;
        // Hidden layers alternate between the two scratch vectors.
        let (mut input, mut spare): (&mut [f32], &mut [f32]) = (a, b);
        for (k, l) in self.layers.iter().enumerate() {
            if k == last {
                let x_in: &[f32] = if k == 0 { x } else { &input[..l.d_in] };
                l.forward(x_in, out, None);
            } else if k == 0 {
                l.forward(x, &mut input[..l.d_out], Some(self.activation));
            } else {
                l.forward(
                    &input[..l.d_in],
                    &mut spare[..l.d_out],
                    Some(self.activation),
                );
                std::mem::swap(&mut input, &mut spare);
            }
        }
    }
}

/// Plain-Rust copy of an [`ActorCritic`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlainActorCritic {
    /// The actor (Gaussian mean).
    pub actor: PlainMlp,
    /// The critic (value).
    pub critic: PlainMlp,
    /// Log standard deviation per action component.
    pub log_std: Vec<f32>,
    scratch: Vec<f32>,
}

impl PlainActorCritic {
    /// Copies the weights of a burn [`ActorCritic`].
    pub fn from_module(m: &ActorCritic) -> Self {
        let actor = PlainMlp::from_module(&m.actor);
        let critic = PlainMlp::from_module(&m.critic);
        let scratch = vec![0.0; 2 * actor.widest().max(critic.widest())];
        PlainActorCritic {
            log_std: m.log_std_values(),
            actor,
            critic,
            scratch,
        }
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.actor.d_in()
    }
    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.actor.d_out()
    }

    /// Gaussian mean of one (normalised) observation.
    pub fn mean(&mut self, obs: &[f32], out: &mut [f32]) {
        self.actor.forward(obs, &mut self.scratch, out);
    }

    /// Value of one (normalised) observation.
    pub fn value(&mut self, obs: &[f32]) -> f32 {
        let mut v = [0.0f32];
        self.critic.forward(obs, &mut self.scratch, &mut v);
        v[0]
    }
}

#[cfg(test)]
mod dense_tests {
    use super::*;

    #[test]
    fn the_plain_forward_pass_is_burns_for_any_depth_and_activation() {
        let device = Device::flex();
        for (hidden, activation) in [
            (vec![64, 64], Activation::Tanh),
            (vec![64, 64, 64], Activation::Tanh),
            (vec![7], Activation::Relu),
            (vec![32, 8, 16], Activation::Relu),
        ] {
            let spec = MlpSpec { hidden, activation };
            let shapes = Networks {
                actor: spec.clone(),
                critic: spec.clone(),
            };
            let m = ActorCritic::new(11, 2, &shapes, 0.0, 5, &device);
            let x: Vec<f32> = (0..11).map(|k| (k as f32 * 0.7).sin() * 2.0).collect();
            let burn_out = m
                .actor
                .forward(Tensor::<2>::from_data(
                    TensorData::new(x.clone(), [1, 11]),
                    &device,
                ))
                .into_data()
                .try_into_vec::<f32>()
                .unwrap();
            let mut plain = PlainActorCritic::from_module(&m);
            let mut out = [0.0f32; 2];
            plain.mean(&x, &mut out);
            for (a, b) in out.iter().zip(&burn_out) {
                assert!(
                    (a - b).abs() <= 1e-5 * (1.0 + b.abs()),
                    "{spec:?}: {out:?} vs {burn_out:?}"
                );
            }
            assert_eq!(m.shapes(), shapes);
        }
    }

    #[test]
    fn blocked_dense_forward_is_the_plain_loop_bit_for_bit() {
        for (d_in, d_out) in [
            (26, 64),
            (64, 64),
            (64, 1),
            (7, 15),
            (7, 16),
            (5, 17),
            (3, 80),
            (9, 130),
        ] {
            let w: Vec<f32> = (0..d_in * d_out)
                .map(|k| ((k * 7919 % 1000) as f32 * 0.0137).sin())
                .collect();
            let b: Vec<f32> = (0..d_out).map(|k| (k as f32 * 0.31).cos()).collect();
            let x: Vec<f32> = (0..d_in).map(|k| (k as f32 * 1.7).sin() * 3.0).collect();
            for activation in [None, Some(Activation::Tanh), Some(Activation::Relu)] {
                let mut want = b.clone();
                for (i, &xi) in x.iter().enumerate() {
                    for (c, o) in want.iter_mut().enumerate() {
                        *o += xi * w[i * d_out + c];
                    }
                }
                match activation {
                    Some(Activation::Tanh) => want.iter_mut().for_each(|o| *o = fast_tanh(*o)),
                    Some(Activation::Relu) => want.iter_mut().for_each(|o| *o = o.max(0.0)),
                    None => {}
                }
                let mut got = vec![f32::NAN; d_out];
                dense_forward(&w, &b, &x, &mut got, activation);
                let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&got), bits(&want), "{d_in} × {d_out}, {activation:?}");
            }
        }
    }
}
