//! Separate actor and critic MLPs — the paper's two tanh layers of 64 units (§3.5) by
//! default, any depth, widths and activation through `[network]` — as a burn module for
//! training, and the same weights as a plain-Rust forward pass for rollouts, evaluation and
//! onboard use (no autodiff, no tensor allocation).

use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::prelude::*;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

use crate::agents::network::{Activation, MlpSpec, Networks};
use crate::agents::nn::adam::Slot;
use crate::agents::nn::flat::MlpParams;
use crate::agents::nn::module::{Mlp, orthogonal_linear};
use crate::agents::nn::plain::PlainMlp;
use crate::agents::ppo::fused::Params;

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

/// The PPO networks: actor (Gaussian mean), state-independent log-std, critic.
#[derive(Module, Debug)]
pub struct ActorCritic {
    /// Observation → Gaussian mean.
    pub actor: Mlp,
    /// Observation → value.
    pub critic: Mlp,
    /// Log standard deviation per action component.
    pub log_std: Param<Tensor<1>>,
    /// Observation → expected cost (PPO-Lagrangian's second value network; the critic's
    /// shape).
    pub cost_critic: Option<Mlp>,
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
        Self::new_with(obs_dim, act_dim, shapes, log_std_init, seed, false, device)
    }

    /// [`ActorCritic::new`], with a cost critic when `cost_critic` (initialised after the
    /// critic from the same stream, so the actor and the critic are PPO's).
    pub fn new_with(
        obs_dim: usize,
        act_dim: usize,
        shapes: &Networks,
        log_std_init: f64,
        seed: u64,
        cost_critic: bool,
        device: &Device,
    ) -> Self {
        Self::with_critic_input(
            obs_dim,
            obs_dim,
            act_dim,
            shapes,
            log_std_init,
            seed,
            cost_critic,
            device,
        )
    }

    /// [`ActorCritic::new_with`] with a critic (and cost critic) reading `critic_dim`
    /// values instead of the observation (MAPPO's centralised critic).
    #[allow(clippy::too_many_arguments)]
    pub fn with_critic_input(
        obs_dim: usize,
        critic_dim: usize,
        act_dim: usize,
        shapes: &Networks,
        log_std_init: f64,
        seed: u64,
        cost_critic: bool,
        device: &Device,
    ) -> Self {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let actor = Mlp::new(obs_dim, &shapes.actor, act_dim, 0.01, &mut rng, device);
        let critic = Mlp::new(critic_dim, &shapes.critic, 1, 1.0, &mut rng, device);
        ActorCritic {
            actor,
            critic,
            log_std: Param::from_tensor(Tensor::full([act_dim], log_std_init, device)),
            cost_critic: cost_critic
                .then(|| Mlp::new(critic_dim, &shapes.critic, 1, 1.0, &mut rng, device)),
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
    /// actor's layers (weight, bias), the critic's, the log-std, the cost critic's.
    pub fn slots(&self) -> Vec<Slot> {
        let mut out = self.actor.slots("actor");
        out.extend(self.critic.slots("critic"));
        out.push(Slot {
            id: self.log_std.id,
            shape: self.log_std.val().dims().to_vec(),
            path: "log_std".to_string(),
        });
        if let Some(c) = &self.cost_critic {
            out.extend(c.slots("cost_critic"));
        }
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
            cost_critic: match (self.cost_critic, &p.cost_critic) {
                (Some(m), Some(c)) => Some(set_mlp(m, c)),
                (None, None) => None,
                _ => unreachable!("the parameters are the model's"),
            },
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

    /// Width of the critic's input (the observation's, or MAPPO's critic input).
    pub fn critic_dim(&self) -> usize {
        self.critic.d_in()
    }

    /// Value of one critic input (the normalised observation, or MAPPO's row).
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
}
