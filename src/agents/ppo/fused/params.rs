//! The fast path's flat parameter and gradient buffers, in the slot order Adam steps them.

use std::time::Duration;

use burn::prelude::*;

use crate::agents::ppo::network::{ActorCritic, Mlp};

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

    pub(crate) fn add(&mut self, other: &MlpParams) {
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
