//! The SAC schedule: every hyper-parameter is one documented field of the experiment's
//! `[algorithm.sac]` table (the run's budget, cadence and threads are `[run]`'s, the networks
//! `[network]`'s: SB3's 2×256 ReLU by default). `Default` holds Stable-Baselines3's SAC
//! defaults (SB3 2.x `SAC.__init__`), the names are CleanRL's `sac_continuous_action.py`'s
//! where SB3 has none.

use serde::{Deserialize, Serialize};

use crate::fields::{Field, Limit, Real, Violation};

/// How SAC's gradients are computed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Gradient {
    /// Hand-derived backward passes on the fixed-order kernels, the minibatch's rows split
    /// into chunks over the update threads (any MLP shape; the same bits on every CPU and
    /// thread count).
    #[default]
    Fast,
    /// The same losses in burn's tensor ops, differentiated by burn's autodiff (the
    /// reference the fast path is tested against; slower, see the performance page).
    Autodiff,
}

/// SAC hyper-parameters.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SacConfig {
    /// Environments stepped together (one batched policy pass per step).
    pub num_envs: usize,
    /// Transitions the replay buffer holds (the oldest are overwritten).
    pub buffer_size: usize,
    /// Environment steps (all environments together) of uniformly random actions before
    /// the first gradient step.
    pub learning_starts: u64,
    /// Transitions per gradient step, drawn uniformly with replacement.
    pub batch_size: usize,
    /// Adam learning rate of the actor, the critics and the entropy coefficient.
    pub learning_rate: f64,
    /// Adam ε.
    pub adam_eps: f64,
    /// Discount γ.
    pub gamma: f64,
    /// Polyak coefficient τ of the target critics: `θ' ← (1 − τ)·θ' + τ·θ`.
    pub tau: f64,
    /// Vector steps (one step of every environment) between two updates.
    pub train_freq: usize,
    /// Gradient steps per update.
    pub gradient_steps: usize,
    /// Gradient steps between two Polyak updates of the target critics.
    pub target_update_interval: usize,
    /// Tune the entropy coefficient α towards `target_entropy` (SB3's `ent_coef = "auto"`).
    pub autotune: bool,
    /// The entropy coefficient α: its initial value when `autotune`, else fixed.
    pub ent_coef: f64,
    /// The entropy the tuning aims at (absent: −|A|, the number of action components).
    pub target_entropy: Option<f64>,
    /// Lower clamp of the actor's log standard deviation.
    pub log_std_min: f64,
    /// Upper clamp of the actor's log standard deviation.
    pub log_std_max: f64,
    /// Vector steps per iteration: one training-log row, and the unit of
    /// `run.checkpoint_every`.
    pub iteration_steps: usize,
    /// How the gradients are computed: `fast` (hand-derived) or `autodiff` (burn).
    pub gradient: Gradient,
}

impl Default for SacConfig {
    /// Stable-Baselines3's SAC: 1 env, buffer 10⁶, learning starts 100, batch 256, lr 3e-4
    /// for all three optimizers (PyTorch Adam, ε 1e-8), γ 0.99, τ 0.005, train frequency 1,
    /// 1 gradient step, target update every step, `ent_coef = "auto_1.0"` (tuned from 1.0
    /// towards −|A|), log-std clamped to [−20, 2]. (SB3's 2×256 ReLU networks are SAC's
    /// default `[network]`.) One log row per 1,000 vector steps.
    fn default() -> Self {
        SacConfig {
            num_envs: 1,
            buffer_size: 1_000_000,
            learning_starts: 100,
            batch_size: 256,
            learning_rate: 3e-4,
            adam_eps: 1e-8,
            gamma: 0.99,
            tau: 0.005,
            train_freq: 1,
            gradient_steps: 1,
            target_update_interval: 1,
            autotune: true,
            ent_coef: 1.0,
            target_entropy: None,
            log_std_min: -20.0,
            log_std_max: 2.0,
            iteration_steps: 1000,
            gradient: Gradient::Fast,
        }
    }
}

/// Bytes one stored transition takes: observation and next observation, action and reward
/// as f32, and the terminated flag as one byte.
pub fn transition_bytes(obs_dim: usize, act_dim: usize) -> u64 {
    (4 * (2 * obs_dim + act_dim + 1) + 1) as u64
}

impl SacConfig {
    /// The replay buffer's memory when full, in bytes.
    pub fn buffer_bytes(&self, obs_dim: usize, act_dim: usize) -> u64 {
        self.buffer_size as u64 * transition_bytes(obs_dim, act_dim)
    }

    /// The entropy target: `target_entropy`, or −|A|.
    pub fn target_entropy(&self, act_dim: usize) -> f64 {
        self.target_entropy.unwrap_or(-(act_dim as f64))
    }

    /// The consistency between fields, once each is within its limit ([`FIELDS`]). Field
    /// names are relative to `[algorithm.sac]`.
    pub fn check_consistency(&self) -> Result<(), Violation> {
        let fail = |f: &str, m: String| {
            Err(Violation {
                field: f.to_string(),
                message: m,
            })
        };
        if self.batch_size > self.buffer_size {
            return fail(
                "batch_size",
                format!(
                    "{} is more than the buffer holds (buffer_size = {})",
                    self.batch_size, self.buffer_size
                ),
            );
        }
        if self.log_std_min >= self.log_std_max {
            return fail(
                "log_std_min",
                format!(
                    "{} is not below log_std_max = {}",
                    self.log_std_min, self.log_std_max
                ),
            );
        }
        if self.buffer_size < self.num_envs {
            return fail(
                "buffer_size",
                format!(
                    "{} cannot hold one step of the {} environments",
                    self.buffer_size, self.num_envs
                ),
            );
        }
        Ok(())
    }
}

const fn f(path: &'static str, unit: &'static str, limit: Limit, doc: &'static str) -> Field {
    Field::new(path, unit, limit, doc)
}

/// `[algorithm.sac]`'s fields.
pub const FIELDS: &[Field] = &[
    f(
        "num_envs",
        "envs",
        Limit::Int(1, 4096),
        "environments stepped together (one batched policy pass per step)",
    ),
    f(
        "buffer_size",
        "transitions",
        Limit::Int(1, 1 << 32),
        "transitions the replay buffer holds (the oldest are overwritten); its memory is checked before training",
    ),
    f(
        "learning_starts",
        "steps",
        Limit::Int(0, 1_000_000_000_000),
        "environment steps of uniformly random actions before the first gradient step",
    ),
    f(
        "batch_size",
        "transitions",
        Limit::Int(1, 1 << 20),
        "transitions per gradient step, drawn uniformly with replacement",
    ),
    f(
        "learning_rate",
        "-",
        Limit::POSITIVE,
        "Adam learning rate of the actor, the critics and the entropy coefficient",
    ),
    f("adam_eps", "-", Limit::POSITIVE, "Adam ε"),
    f("gamma", "-", Limit::UNIT, "discount γ"),
    f(
        "tau",
        "-",
        Limit::UNIT,
        "Polyak coefficient of the target critics: θ' ← (1 − τ)·θ' + τ·θ",
    ),
    f(
        "train_freq",
        "vector steps",
        Limit::Int(1, 1 << 20),
        "vector steps (one step of every environment) between two updates",
    ),
    f(
        "gradient_steps",
        "-",
        Limit::Int(1, 1 << 20),
        "gradient steps per update",
    ),
    f(
        "target_update_interval",
        "gradient steps",
        Limit::Int(1, 1 << 20),
        "gradient steps between two Polyak updates of the target critics",
    ),
    f(
        "autotune",
        "-",
        Limit::Flag,
        "tune the entropy coefficient α towards target_entropy (SB3's ent_coef = \"auto\")",
    ),
    f(
        "ent_coef",
        "-",
        Limit::POSITIVE,
        "the entropy coefficient α: its initial value when autotune, else fixed",
    ),
    f(
        "target_entropy",
        "nats",
        Limit::Real(Real::Magnitude(1.0e6)),
        "the entropy the tuning aims at (absent: −|A|, minus the number of action components)",
    ),
    f(
        "log_std_min",
        "-",
        Limit::Real(Real::Within(-50.0, 10.0)),
        "lower clamp of the actor's log standard deviation",
    ),
    f(
        "log_std_max",
        "-",
        Limit::Real(Real::Within(-50.0, 10.0)),
        "upper clamp of the actor's log standard deviation",
    ),
    f(
        "iteration_steps",
        "vector steps",
        Limit::Int(1, 1 << 30),
        "vector steps per iteration: one training-log row, the unit of run.checkpoint_every",
    ),
    f(
        "gradient",
        "-",
        Limit::Choice(&["fast", "autodiff"]),
        "how the gradients are computed: fast (hand-derived kernels) | autodiff (burn, the reference)",
    ),
];
