//! The PPO schedule: every hyper-parameter is one documented field of the experiment's
//! `[algorithm.ppo]` table (the run's budget, cadence and threads are `[run]`'s, the networks
//! `[network]`'s). `Default` holds OpenAI Baselines' ppo2 MuJoCo defaults (the paper trained
//! with Baselines and gives no other values, paper §3.5 and §4).

use serde::{Deserialize, Serialize};

use crate::agents::ppo::closest_approach::{ClosestApproach, IntruderFeatures};
use crate::agents::ppo::slots::{IntruderSlots, SlotSort};
use crate::fields::{Field, Limit, Real, Violation};

/// PPO hyper-parameters (CleanRL `ppo_continuous_action.py` names).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Environments stepped together (one batched policy pass per step).
    pub num_envs: usize,
    /// Steps per environment per rollout; the batch is `num_envs × num_steps`.
    pub num_steps: usize,
    /// Minibatches per epoch; the minibatch is `batch / num_minibatches`.
    pub num_minibatches: usize,
    /// Passes over each batch.
    pub update_epochs: usize,
    /// Adam learning rate (annealed linearly to 0 when `anneal_lr`).
    pub learning_rate: f64,
    /// Anneal the learning rate linearly to 0 over the run.
    pub anneal_lr: bool,
    /// Adam ε.
    pub adam_eps: f64,
    /// Discount γ.
    pub gamma: f64,
    /// GAE λ.
    pub gae_lambda: f64,
    /// Normalise advantages per minibatch.
    pub norm_adv: bool,
    /// Surrogate clipping ε (paper: 0.2).
    pub clip_coef: f64,
    /// Clip the value update to `clip_coef` around the old value (Baselines does).
    pub clip_vloss: bool,
    /// Entropy bonus β (paper eq. 16).
    pub ent_coef: f64,
    /// Value-loss coefficient.
    pub vf_coef: f64,
    /// Global gradient-norm clip (over all parameters together).
    pub max_grad_norm: f64,
    /// Stop an update's epochs early when the approximate KL exceeds this (off when absent).
    pub target_kl: Option<f64>,
    /// Initial log standard deviation of the Gaussian policy.
    pub log_std_init: f64,
    /// Running mean/variance observation normalisation (Baselines VecNormalize).
    pub normalize_obs: bool,
    /// Scale rewards by the running std of the discounted return (Baselines VecNormalize).
    pub normalize_reward: bool,
    /// Clip normalised observations to ±this.
    pub obs_clip: f64,
    /// Clip scaled rewards to ±this.
    pub reward_clip: f64,
    /// How the policy reads the intruder slots: as observed, or sorted nearest first
    /// before the normaliser (`slots.rs`).
    #[serde(skip_serializing_if = "IntruderSlots::is_observed")]
    pub intruder_slots: IntruderSlots,
    /// What the policy reads in each intruder slot's last two values: `Vref` as observed,
    /// or the closest approach's time and miss distance (`closest_approach.rs`).
    #[serde(skip_serializing_if = "IntruderFeatures::is_observed")]
    pub intruder_features: IntruderFeatures,
}

impl Default for PpoConfig {
    /// Baselines ppo2 `mujoco()` defaults: 1 env, nsteps 2048, 32 minibatches, 10 epochs,
    /// lr 3e-4 annealed, Adam ε 1e-5, γ 0.99, λ 0.95, clip 0.2 (value clipped too), ent 0,
    /// vf 0.5, max grad norm 0.5, log-std 0, VecNormalize on with clip 10; the intruder slots
    /// and their values read as observed (the paper's). (Baselines' 1 M steps are `[run]`'s default, its 2×64
    /// tanh networks PPO's default `[network]`.)
    fn default() -> Self {
        PpoConfig {
            num_envs: 1,
            num_steps: 2048,
            num_minibatches: 32,
            update_epochs: 10,
            learning_rate: 3e-4,
            anneal_lr: true,
            adam_eps: 1e-5,
            gamma: 0.99,
            gae_lambda: 0.95,
            norm_adv: true,
            clip_coef: 0.2,
            clip_vloss: true,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: None,
            log_std_init: 0.0,
            normalize_obs: true,
            normalize_reward: true,
            obs_clip: 10.0,
            reward_clip: 10.0,
            intruder_slots: IntruderSlots::Observed,
            intruder_features: IntruderFeatures::Observed,
        }
    }
}

impl PpoConfig {
    /// The policy's fixed stages on `exp`'s intruder slots, as `intruder_slots` and
    /// `intruder_features` ask: the sort's slots, then the closest approach's.
    pub fn slot_stages(
        &self,
        exp: &crate::sim::Scenario,
    ) -> (Option<SlotSort>, Option<ClosestApproach>) {
        (
            SlotSort::of(self.intruder_slots, exp),
            (self.intruder_features == IntruderFeatures::ClosestApproach)
                .then(|| ClosestApproach::of(exp)),
        )
    }

    /// Samples per rollout.
    pub fn batch_size(&self) -> usize {
        self.num_envs * self.num_steps
    }
    /// Samples per minibatch.
    pub fn minibatch_size(&self) -> usize {
        self.batch_size() / self.num_minibatches.max(1)
    }
    /// Iterations needed for `total_timesteps` (rounded up).
    pub fn num_iterations(&self, total_timesteps: u64) -> usize {
        (total_timesteps as usize).div_ceil(self.batch_size().max(1))
    }

    /// This schedule with the PPO fields of `table` over it (an algorithm's sub-table that
    /// overrides `[algorithm.ppo]`, as PPO-Lagrangian's and MAPPO's do). An unknown field
    /// or a bad value is an error naming it (relative to that sub-table).
    pub fn overridden(&self, table: &toml::Table) -> Result<PpoConfig, Violation> {
        let mut merged = match toml::Value::try_from(self) {
            Ok(toml::Value::Table(t)) => t,
            _ => unreachable!("PpoConfig serialises to a table"),
        };
        for (k, v) in table {
            merged.insert(k.clone(), v.clone());
        }
        toml::Value::Table(merged)
            .try_into()
            .map_err(|e: toml::de::Error| {
                let message = e.message().trim().to_string();
                // "unknown field `x`, expected one of `a`, …" names x first.
                let unknown = message
                    .strip_prefix("unknown field `")
                    .and_then(|rest| rest.split('`').next())
                    .filter(|k| table.contains_key(*k));
                let field = unknown
                    .or_else(|| {
                        table
                            .keys()
                            .map(String::as_str)
                            .find(|k| message.contains(&format!("`{k}`")))
                    })
                    .unwrap_or_default()
                    .to_string();
                Violation { field, message }
            })
    }

    /// The consistency between fields, once each is within its limit ([`FIELDS`]): the
    /// batch splits into minibatches of 2 or more, and one rollout's observations fit
    /// [`MAX_BATCH_FLOATS`] for an observation of `obs_dim` values. Field names are relative
    /// to `[algorithm.ppo]`.
    pub fn check_consistency(&self, obs_dim: usize) -> Result<(), Violation> {
        let fail = |f: &str, m: String| {
            Err(Violation {
                field: f.to_string(),
                message: m,
            })
        };
        if !self.batch_size().is_multiple_of(self.num_minibatches) {
            return fail(
                "num_minibatches",
                format!(
                    "{} does not divide the batch of {} (num_envs × num_steps)",
                    self.num_minibatches,
                    self.batch_size()
                ),
            );
        }
        if self.minibatch_size() < 2 {
            return fail(
                "num_minibatches",
                "leaves minibatches of 1 sample (advantage normalisation needs 2 or more)".into(),
            );
        }
        let floats = self.batch_size() as u64 * obs_dim as u64;
        if floats > MAX_BATCH_FLOATS {
            return fail(
                "num_envs",
                format!(
                    "a batch of {} samples × {obs_dim} observation values = {floats} floats; at most {MAX_BATCH_FLOATS}",
                    self.batch_size(),
                ),
            );
        }
        Ok(())
    }
}

/// Most observation values in one PPO batch (`num_envs × num_steps × observation length`):
/// 2²⁶ f32, 256 MiB per rollout buffer.
pub const MAX_BATCH_FLOATS: u64 = 1 << 26;

const fn f(path: &'static str, unit: &'static str, limit: Limit, doc: &'static str) -> Field {
    Field::new(path, unit, limit, doc)
}

/// `[algorithm.ppo]`'s fields.
pub const FIELDS: &[Field] = &[
    f(
        "num_envs",
        "envs",
        Limit::Int(1, 4096),
        "environments stepped together (one batched policy pass per step)",
    ),
    f(
        "num_steps",
        "steps",
        Limit::Int(1, 1 << 20),
        "steps per environment per rollout; the batch is num_envs × num_steps",
    ),
    f(
        "num_minibatches",
        "-",
        Limit::Int(1, 1 << 30),
        "minibatches per epoch; it must divide the batch",
    ),
    f(
        "update_epochs",
        "-",
        Limit::Int(1, 1000),
        "passes over each batch",
    ),
    f(
        "learning_rate",
        "-",
        Limit::POSITIVE,
        "Adam learning rate (annealed linearly to 0 when anneal_lr)",
    ),
    f(
        "anneal_lr",
        "-",
        Limit::Flag,
        "anneal the learning rate linearly to 0 over the run",
    ),
    f("adam_eps", "-", Limit::POSITIVE, "Adam ε"),
    f("gamma", "-", Limit::UNIT, "discount γ"),
    f("gae_lambda", "-", Limit::UNIT, "GAE λ"),
    f(
        "norm_adv",
        "-",
        Limit::Flag,
        "normalise advantages per minibatch",
    ),
    f(
        "clip_coef",
        "-",
        Limit::POSITIVE,
        "surrogate clipping ε (paper: 0.2)",
    ),
    f(
        "clip_vloss",
        "-",
        Limit::Flag,
        "clip the value update to clip_coef around the old value",
    ),
    f(
        "ent_coef",
        "-",
        Limit::ZERO_OR_POSITIVE,
        "entropy bonus β (paper eq. 16)",
    ),
    f(
        "vf_coef",
        "-",
        Limit::ZERO_OR_POSITIVE,
        "value-loss coefficient",
    ),
    f(
        "max_grad_norm",
        "-",
        Limit::POSITIVE,
        "global gradient-norm clip (over all parameters together)",
    ),
    f(
        "target_kl",
        "-",
        Limit::POSITIVE,
        "stop an update's epochs early above this approximate KL (absent: off)",
    ),
    f(
        "log_std_init",
        "-",
        Limit::Real(Real::Within(-20.0, 5.0)),
        "initial log standard deviation of the Gaussian policy",
    ),
    f(
        "normalize_obs",
        "-",
        Limit::Flag,
        "running mean/variance observation normalisation (VecNormalize)",
    ),
    f(
        "normalize_reward",
        "-",
        Limit::Flag,
        "scale rewards by the running std of the discounted return (VecNormalize)",
    ),
    f(
        "obs_clip",
        "-",
        Limit::POSITIVE,
        "clip normalised observations to ±this",
    ),
    f(
        "reward_clip",
        "-",
        Limit::POSITIVE,
        "clip scaled rewards to ±this",
    ),
    f(
        "intruder_slots",
        "-",
        Limit::Choice(IntruderSlots::NAMES),
        "how the policy reads the intruder slots: observed (as listed) | nearest_first (sorted by distance before the normaliser, whatever order the intruders are listed in) | most_urgent_first (sorted by the predicted time to loss of separation, soonest first, those without one within 120 s after them nearest first)",
    ),
    f(
        "intruder_features",
        "-",
        Limit::Choice(IntruderFeatures::NAMES),
        "what the policy reads in each intruder slot's last two values: observed (Vref) | closest_approach (the closest approach's time over 120 s and its miss distance over the position scale, if both keep flying as they do)",
    ),
];
