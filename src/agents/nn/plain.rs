//! The plain-Rust forward pass of one input (no autodiff, no tensors): what evaluation and an
//! onboard copy of a trained policy run.

use multiversion::multiversion;

use crate::agents::network::Activation;
use crate::agents::nn::flat::MlpParams;
use burn::nn::Linear;

use crate::agents::nn::module::Mlp;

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

    /// The MLP of flat buffers `p` with `activation`.
    pub fn from_params(p: &MlpParams, activation: Activation) -> Self {
        PlainMlp {
            layers: p
                .w
                .iter()
                .zip(&p.b)
                .zip(p.dims.windows(2))
                .map(|((w, b), d)| Dense {
                    d_in: d[0],
                    d_out: d[1],
                    w: w.clone(),
                    b: b.clone(),
                })
                .collect(),
            activation,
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

#[cfg(test)]
mod tests {
    use super::*;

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
