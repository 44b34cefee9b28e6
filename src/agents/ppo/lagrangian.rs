//! PPO-Lagrangian (Ray, Achiam & Amodei 2019, "Benchmarking Safe Exploration in Deep
//! Reinforcement Learning"; OmniSafe's `PPOLag`): PPO with a per-step cost — the
//! environment's conflict flag (a step that ends inside a separation zone or crosses one) —
//! a cost critic beside the reward critic, cost advantages by GAE, and a Lagrange multiplier
//! λ ≥ 0 that each iteration moves towards keeping the mean episode cost `J_c` at
//! `cost_limit`: `L(λ) = −λ·(J_c − d)`, one Adam step, then λ clamped to `[0, lambda_max]`
//! (OmniSafe's `Lagrange.update_lagrange_multiplier`). The policy is PPO's clipped surrogate
//! on the combined advantage `(Â_r − λ·Â_c) / (1 + λ)` (OmniSafe's `_compute_adv_surrogate`),
//! with `Â_r` standardised over the batch and `Â_c` centred (OmniSafe's buffer); the update
//! itself is PPO's (`update.rs`, the fast path included), the cost critic trained by the same
//! value loss in the same optimizer step.
//!
//! `[algorithm.ppo_lagrangian]` holds the fields below and any field of `[algorithm.ppo]`,
//! which it overrides; the rest of PPO's schedule is the file's `[algorithm.ppo]`.

use serde::{Deserialize, Serialize};

use crate::agents::log::series;
use crate::agents::nn::adam::{Adam, AdamState};
use crate::agents::ppo::config::PpoConfig;
use crate::fields::{Field, Limit, Violation};

/// PPO-Lagrangian's own hyper-parameters, and the PPO fields it overrides.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default)]
pub struct LagrangianConfig {
    /// The mean episode cost the multiplier aims at (`d`), in conflict steps per episode.
    pub cost_limit: f64,
    /// λ at the start of training.
    pub lambda_init: f64,
    /// Adam learning rate of λ.
    pub lambda_lr: f64,
    /// Upper clamp of λ (absent: none).
    pub lambda_max: Option<f64>,
    /// Discount of the cost returns.
    pub cost_gamma: f64,
    /// GAE λ of the cost advantages.
    pub cost_gae_lambda: f64,
    /// Fields of `[algorithm.ppo]` overridden for this algorithm.
    #[serde(flatten)]
    pub ppo: toml::Table,
}

impl Default for LagrangianConfig {
    /// OmniSafe's PPOLag: λ from 0.001, Adam at 0.035, no upper clamp, cost γ 0.99 and GAE
    /// λ 0.95. The cost limit is the workbench's: 0.02 conflict steps per episode, valid on
    /// every paper case (a static case's episode cost is 0 or 1: there it allows a 2 %
    /// crash rate; OmniSafe's 25 is for 1,000-step Safety-Gymnasium episodes).
    fn default() -> Self {
        LagrangianConfig {
            cost_limit: 0.02,
            lambda_init: 0.001,
            lambda_lr: 0.035,
            lambda_max: None,
            cost_gamma: 0.99,
            cost_gae_lambda: 0.95,
            ppo: toml::Table::new(),
        }
    }
}

impl LagrangianConfig {
    /// PPO's schedule for this algorithm: `base` (the file's `[algorithm.ppo]`) with this
    /// table's PPO fields over it. An unknown field or a bad value is an error naming it
    /// (relative to `[algorithm.ppo_lagrangian]`).
    pub fn schedule(&self, base: &PpoConfig) -> Result<PpoConfig, Violation> {
        base.overridden(&self.ppo)
    }

    /// The cost limit against the most an episode can cost: 1 where a conflict ends the
    /// episode, else its step cap.
    pub fn check(&self, max_episode_cost: f64) -> Result<(), Violation> {
        if self.cost_limit > max_episode_cost {
            return Err(Violation {
                field: "cost_limit".into(),
                message: format!(
                    "{} is more than an episode can cost here ({max_episode_cost} conflict steps: {})",
                    self.cost_limit,
                    if max_episode_cost == 1.0 {
                        "a conflict ends the episode"
                    } else {
                        "the episode's step cap"
                    }
                ),
            });
        }
        if let Some(max) = self.lambda_max
            && max < self.lambda_init
        {
            return Err(Violation {
                field: "lambda_max".into(),
                message: format!("{max} is below lambda_init = {}", self.lambda_init),
            });
        }
        Ok(())
    }
}

/// The multiplier and its optimizer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Multiplier {
    /// λ.
    pub lambda: f32,
    /// Its Adam state (ε 1e-8, PyTorch's default, as OmniSafe's `torch.optim.Adam`).
    pub adam: AdamState,
}

impl Multiplier {
    /// λ at `init`.
    pub fn new(init: f64) -> Self {
        Multiplier {
            lambda: init as f32,
            adam: Adam::new(1e-8).state(),
        }
    }

    /// One update from the mean episode cost `jc`: `dL/dλ = −(J_c − d)`, an Adam step at
    /// `lr`, then λ clamped to `[0, max]`.
    pub fn update(&mut self, jc: f64, limit: f64, lr: f64, max: Option<f64>) {
        let mut adam = Adam::from_state(1e-8, &self.adam);
        let g = [-((jc - limit) as f32)];
        adam.step(lr, &mut [std::slice::from_mut(&mut self.lambda)], &[&g]);
        self.lambda = self.lambda.max(0.0);
        if let Some(max) = max {
            self.lambda = self.lambda.min(max as f32);
        }
        self.adam = adam.state();
    }
}

/// The combined advantage `(Â_r − λ·Â_c) / (1 + λ)`, with `Â_r` standardised over the batch
/// (sample standard deviation, + 1e-8) and `Â_c` centred.
pub fn combine_advantages(reward: &mut [f32], cost: &[f32], lambda: f32) {
    let n = reward.len().max(1) as f64;
    let mean_r = reward.iter().map(|&x| x as f64).sum::<f64>() / n;
    let var_r = reward
        .iter()
        .map(|&x| (x as f64 - mean_r).powi(2))
        .sum::<f64>()
        / (reward.len().max(2) - 1) as f64;
    let sd = var_r.sqrt() + 1e-8;
    let mean_c = cost.iter().map(|&x| x as f64).sum::<f64>() / n;
    let l = lambda as f64;
    for (r, &c) in reward.iter_mut().zip(cost) {
        let ar = (*r as f64 - mean_r) / sd;
        let ac = c as f64 - mean_c;
        *r = ((ar - l * ac) / (1.0 + l)) as f32;
    }
}

crate::metric_table! {
    /// PPO-Lagrangian's metrics of one iteration, after PPO's.
    LagrangianMetrics, LAGRANGIAN;
    episode_cost: "mean cost (conflict steps) of the episodes finished in this iteration's rollout: the J_c λ is updated with",
        series("Cost", [214, 39, 40]), wall_clock = false;
    lagrange_multiplier: "the Lagrange multiplier λ after this iteration's update",
        series("Cost", [31, 119, 180]), wall_clock = false;
    cost_value_loss: "the cost critic's value loss, mean over the last epoch's minibatches",
        series("Losses", [255, 127, 14]), wall_clock = false;
}

/// PPO-Lagrangian's columns: PPO's, then [`LAGRANGIAN`].
pub fn metrics() -> &'static [crate::agents::log::Metric] {
    static ALL: std::sync::LazyLock<Vec<crate::agents::log::Metric>> =
        std::sync::LazyLock::new(|| {
            crate::agents::ppo::log::METRICS
                .iter()
                .chain(LAGRANGIAN)
                .cloned()
                .collect()
        });
    &ALL
}

const fn f(path: &'static str, unit: &'static str, limit: Limit, doc: &'static str) -> Field {
    Field::new(path, unit, limit, doc)
}

/// `[algorithm.ppo_lagrangian]`'s own fields (any field of `[algorithm.ppo]` may be given
/// here too, overriding it).
pub const FIELDS: &[Field] = &[
    f(
        "cost_limit",
        "conflict steps",
        Limit::ZERO_OR_POSITIVE,
        "the mean episode cost λ aims at; at most what an episode can cost (1 where a conflict ends it, else the step cap)",
    ),
    f(
        "lambda_init",
        "-",
        Limit::ZERO_OR_POSITIVE,
        "the Lagrange multiplier λ at the start of training",
    ),
    f("lambda_lr", "-", Limit::POSITIVE, "Adam learning rate of λ"),
    f(
        "lambda_max",
        "-",
        Limit::ZERO_OR_POSITIVE,
        "upper clamp of λ (absent: none)",
    ),
    f(
        "cost_gamma",
        "-",
        Limit::UNIT,
        "discount of the cost returns",
    ),
    f(
        "cost_gae_lambda",
        "-",
        Limit::UNIT,
        "GAE λ of the cost advantages",
    ),
];
