//! SAC's networks (Haarnoja et al. 2018; SB3's `SACPolicy`): an actor MLP from the
//! observation to the squashed Gaussian's mean and log standard deviation (one output layer
//! of 2·|A| units: SB3's separate `mu` and `log_std` heads on the same latent, side by side),
//! two Q networks from (observation, action) to a value, their Polyak-averaged targets, and
//! the log of the entropy coefficient. Flat buffers while training ([`SacParams`]); a burn
//! module ([`SacModel`]) in checkpoints and for burn's autodiff.

use burn::module::{Module, Param};
use burn::prelude::*;

use crate::agents::network::Networks;
use crate::agents::nn::adam::Slot;
use crate::agents::nn::flat::MlpParams;
use crate::agents::nn::module::Mlp;

/// SAC's trained values as flat buffers.
#[derive(Debug, Clone, PartialEq)]
pub struct SacParams {
    /// Observation → [μ (|A|), log σ (|A|)], before the clamp of log σ.
    pub actor: MlpParams,
    /// The two Q networks: [observation, action] → Q.
    pub q: [MlpParams; 2],
    /// Their targets.
    pub q_target: [MlpParams; 2],
    /// log α, the entropy coefficient's logarithm (trained when `autotune`).
    pub log_alpha: f32,
}

/// The widths of an MLP from `d_in` through `hidden` to `d_out`.
fn widths(d_in: usize, hidden: &[usize], d_out: usize) -> Vec<usize> {
    std::iter::once(d_in)
        .chain(hidden.iter().copied())
        .chain(std::iter::once(d_out))
        .collect()
}

impl SacParams {
    /// Fresh networks of `shapes` (the actor's, then the critics'), PyTorch's default
    /// initialisation from `rng`, the targets copies of the critics (SB3's
    /// `critic_target.load_state_dict(critic.state_dict())`), α = `ent_coef`.
    pub fn new(
        obs_dim: usize,
        act_dim: usize,
        shapes: &Networks,
        ent_coef: f64,
        rng: &mut impl rand::Rng,
    ) -> Self {
        let actor =
            MlpParams::pytorch_default(&widths(obs_dim, &shapes.actor.hidden, 2 * act_dim), rng);
        let critic = widths(obs_dim + act_dim, &shapes.critic.hidden, 1);
        let q = [
            MlpParams::pytorch_default(&critic, rng),
            MlpParams::pytorch_default(&critic, rng),
        ];
        SacParams {
            actor,
            q_target: q.clone(),
            q,
            log_alpha: (ent_coef as f32).ln(),
        }
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.actor.d_in()
    }

    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.actor.d_out() / 2
    }

    /// The critics' tensors, Q1's then Q2's (the critic optimizer's order).
    pub fn critic_tensors_mut(&mut self) -> Vec<&mut [f32]> {
        let [q1, q2] = &mut self.q;
        let mut out = q1.tensors_mut();
        out.extend(q2.tensors_mut());
        out
    }
}

/// The networks' shapes of a [`SacParams`] (hidden widths), for checks against `[network]`.
pub fn hidden_of(p: &MlpParams) -> Vec<usize> {
    p.dims[1..p.dims.len() - 1].to_vec()
}

/// SAC's networks as a burn module: the checkpoint's model record and burn's autodiff
/// (`autodiff.rs`) use it.
#[derive(Module, Debug)]
pub struct SacModel {
    /// Observation → [μ, log σ].
    pub actor: Mlp,
    /// Q1.
    pub q1: Mlp,
    /// Q2.
    pub q2: Mlp,
    /// Q1's target.
    pub q1_target: Mlp,
    /// Q2's target.
    pub q2_target: Mlp,
    /// log α (one value).
    pub log_alpha: Param<Tensor<1>>,
}

impl SacModel {
    /// The module of `p` (fresh parameter ids) with the activations of `shapes`.
    pub fn from_params(p: &SacParams, shapes: &Networks, device: &Device) -> Self {
        let (a, c) = (shapes.actor.activation, shapes.critic.activation);
        SacModel {
            actor: Mlp::from_params(&p.actor, a, device),
            q1: Mlp::from_params(&p.q[0], c, device),
            q2: Mlp::from_params(&p.q[1], c, device),
            q1_target: Mlp::from_params(&p.q_target[0], c, device),
            q2_target: Mlp::from_params(&p.q_target[1], c, device),
            log_alpha: Param::from_tensor(Tensor::<1>::from_data(
                TensorData::new(vec![p.log_alpha], [1]),
                device,
            )),
        }
    }

    /// The flat values of this module.
    pub fn params(&self) -> SacParams {
        let log_alpha = self
            .log_alpha
            .val()
            .into_data()
            .try_into_vec::<f32>()
            .expect("f32 log α")[0];
        SacParams {
            actor: MlpParams::from_module(&self.actor),
            q: [
                MlpParams::from_module(&self.q1),
                MlpParams::from_module(&self.q2),
            ],
            q_target: [
                MlpParams::from_module(&self.q1_target),
                MlpParams::from_module(&self.q2_target),
            ],
            log_alpha,
        }
    }

    /// The actor optimizer's tensors.
    pub fn actor_slots(&self) -> Vec<Slot> {
        self.actor.slots("actor")
    }

    /// The critic optimizer's tensors: Q1's, then Q2's.
    pub fn critic_slots(&self) -> Vec<Slot> {
        let mut out = self.q1.slots("q1");
        out.extend(self.q2.slots("q2"));
        out
    }

    /// The entropy optimizer's tensor.
    pub fn alpha_slots(&self) -> Vec<Slot> {
        vec![Slot {
            id: self.log_alpha.id,
            shape: vec![1],
            path: "log_alpha".into(),
        }]
    }
}
