//! The fast path's flat parameter and gradient buffers, in the slot order Adam steps them.

use std::time::Duration;

use crate::agents::nn::flat::MlpParams;
use crate::agents::ppo::network::ActorCritic;

/// Every trained tensor of the actor-critic as flat buffers, in the fixed order of
/// [`ActorCritic::slots`]: the actor's layers (weight, bias), the critic's, the log-std, the
/// cost critic's (PPO-Lagrangian). The update steps these with
/// [`crate::agents::nn::adam::Adam`] and writes them back into the burn model once per
/// update.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    /// Actor (policy mean).
    pub actor: MlpParams,
    /// Critic (value).
    pub critic: MlpParams,
    /// State-independent log-std.
    pub log_std: Vec<f32>,
    /// Cost critic (PPO-Lagrangian only).
    pub cost_critic: Option<MlpParams>,
}

impl Params {
    /// The current weights of a burn [`ActorCritic`].
    pub fn from_model(m: &ActorCritic) -> Self {
        Params {
            actor: MlpParams::from_module(&m.actor),
            critic: MlpParams::from_module(&m.critic),
            log_std: m.log_std_values(),
            cost_critic: m.cost_critic.as_ref().map(MlpParams::from_module),
        }
    }

    /// The tensors in [`ActorCritic::slots`] order.
    pub fn tensors(&self) -> Vec<&[f32]> {
        in_slot_order(
            &self.actor,
            &self.critic,
            &self.log_std,
            self.cost_critic.as_ref(),
        )
    }

    /// The tensors in [`ActorCritic::slots`] order, mutable.
    pub fn tensors_mut(&mut self) -> Vec<&mut [f32]> {
        let mut out: Vec<&mut [f32]> = self.actor.tensors_mut().into_iter().collect();
        out.extend(self.critic.tensors_mut());
        out.push(&mut self.log_std);
        if let Some(c) = &mut self.cost_critic {
            out.extend(c.tensors_mut());
        }
        out
    }
}

/// Actor, critic, log-std and cost-critic tensors in [`ActorCritic::slots`] order: the
/// order of [`Params::tensors`] and [`LossGrads::tensors`].
fn in_slot_order<'a>(
    actor: &'a MlpParams,
    critic: &'a MlpParams,
    log_std: &'a [f32],
    cost_critic: Option<&'a MlpParams>,
) -> Vec<&'a [f32]> {
    let mut out: Vec<&[f32]> = actor.tensors().into_iter().collect();
    out.extend(critic.tensors());
    out.push(log_std);
    if let Some(c) = cost_critic {
        out.extend(c.tensors());
    }
    out
}

/// The cost critic's targets in a minibatch (PPO-Lagrangian).
#[derive(Clone, Copy)]
pub struct CostTargets<'a> {
    /// GAE cost returns.
    pub returns: &'a [f32],
    /// Cost values under the rollout's cost critic.
    pub old_values: &'a [f32],
}

/// The minibatch and the loss's coefficients.
pub struct MinibatchData<'a> {
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// Normalised observations, `m × obs_dim`.
    pub obs: &'a [f32],
    /// The critic's own input rows and their width (MAPPO's centralised critic; `None`: the
    /// critic reads `obs`).
    pub critic_obs: Option<(&'a [f32], usize)>,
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
    /// The cost critic's targets (PPO-Lagrangian; trained by the same value loss).
    pub cost: Option<CostTargets<'a>>,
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
    /// The cost critic's value loss (0 without one).
    pub cost_value_loss: f64,
    /// d total / d cost-critic parameters.
    pub cost_critic: Option<MlpParams>,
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
        let cost = self
            .cost_critic
            .as_ref()
            .map_or(0.0, |c| sq(&mut c.values()));
        (sq(&mut self.actor.values())
            + sq(&mut self.critic.values())
            + sq(&mut self.log_std.iter())
            + cost)
            .sqrt()
    }

    /// The gradients in [`Params::tensors`] order.
    pub fn tensors(&self) -> Vec<&[f32]> {
        in_slot_order(
            &self.actor,
            &self.critic,
            &self.log_std,
            self.cost_critic.as_ref(),
        )
    }

    /// Multiplies every gradient by `f`.
    pub fn scale(&mut self, f: f32) {
        self.actor.values_mut().for_each(|g| *g *= f);
        self.critic.values_mut().for_each(|g| *g *= f);
        self.log_std.iter_mut().for_each(|g| *g *= f);
        if let Some(c) = &mut self.cost_critic {
            c.values_mut().for_each(|g| *g *= f);
        }
    }
}
