//! An MLP as a burn module (in → hidden layers, each followed by the activation → out): the
//! form every algorithm's networks take in checkpoints and in burn's autodiff, with the
//! initialisations the trainers use (orthogonal for PPO, PyTorch's default for SAC) drawn
//! from the trainer's own generator.

use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::prelude::*;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

use crate::agents::network::{Activation, MlpSpec};
use crate::agents::nn::adam::Slot;
use crate::agents::nn::flat::MlpParams;

/// An MLP: in → hidden layers (each followed by the activation) → out (no activation).
#[derive(Module, Debug)]
pub struct Mlp {
    /// The linear layers, input side first; the last one is the output head.
    pub layers: Vec<Linear>,
    /// The nonlinearity after each hidden layer.
    #[module(skip)]
    pub activation: Activation,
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

pub(crate) fn orthogonal_linear(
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

    /// An MLP holding the values of `p` (fresh parameter ids), on `device`.
    pub fn from_params(p: &MlpParams, activation: Activation, device: &Device) -> Self {
        let layers =
            p.w.iter()
                .zip(&p.b)
                .zip(p.dims.windows(2))
                .map(|((w, b), d)| Linear {
                    weight: Param::from_tensor(Tensor::<2>::from_data(
                        TensorData::new(w.clone(), [d[0], d[1]]),
                        device,
                    )),
                    bias: Some(Param::from_tensor(Tensor::<1>::from_data(
                        TensorData::new(b.clone(), [d[1]]),
                        device,
                    ))),
                })
                .collect();
        Mlp { layers, activation }
    }

    /// Its trained tensors — id, shape, module path under `prefix` — layer by layer from
    /// the input side, weight then bias: the order of [`MlpParams::tensors`].
    pub fn slots(&self, prefix: &str) -> Vec<Slot> {
        let mut out = Vec::new();
        for (k, l) in self.layers.iter().enumerate() {
            let bias = l.bias.as_ref().expect("biased layers");
            out.push(Slot {
                id: l.weight.id,
                shape: l.weight.val().dims().to_vec(),
                path: format!("{prefix}.layers.{k}.weight"),
            });
            out.push(Slot {
                id: bias.id,
                shape: bias.val().dims().to_vec(),
                path: format!("{prefix}.layers.{k}.bias"),
            });
        }
        out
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

    /// Width of its input.
    pub fn d_in(&self) -> usize {
        self.layers[0].weight.val().dims()[0]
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
