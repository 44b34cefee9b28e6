//! The `[run]` table: run control that is no algorithm's business — the step budget, the
//! threads, the checkpoint cadence and the validation that chooses `best.ckpt`.

use serde::{Deserialize, Serialize};

use crate::fields::{Field, Limit, Real};

/// How a training run is driven.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Environment steps of the whole run (all environments together).
    pub total_timesteps: u64,
    /// Write a checkpoint every this many iterations (and always at the end).
    pub checkpoint_every: usize,
    /// …and whenever this many seconds passed since the last one, so that a kill
    /// (SIGKILL, power loss) loses at most this much training plus one iteration.
    pub checkpoint_every_s: f64,
    /// Evaluate the policy on the validation protocol every this many environment steps
    /// (0: never). The run keeps the best validation policy as `best.ckpt`.
    pub eval_every: u64,
    /// Episodes of each validation evaluation.
    pub eval_episodes: usize,
    /// Keep the policy of every this many environment steps as `policy_<step>.ckpt`
    /// (0: never), as Stable-Baselines3's `CheckpointCallback` does: how a run's policy
    /// changed over training, each one evaluable like `best.ckpt`.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub keep_policy_every: u64,
    /// Threads of the update and of protocol evaluations (absent: the machine's cores).
    /// Results do not depend on it. `compare --jobs` trainings side by side want 1 each.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threads: Option<usize>,
}

impl Default for RunConfig {
    /// Baselines' 1 M steps; checkpoints every 10 iterations or 20 s, whichever comes first;
    /// a 100-episode validation every 100,000 steps (the workbench's model selection, not
    /// Baselines'); no policies kept along the way; every core.
    fn default() -> Self {
        RunConfig {
            total_timesteps: 1_000_000,
            checkpoint_every: 10,
            checkpoint_every_s: 20.0,
            eval_every: 100_000,
            eval_episodes: 100,
            keep_policy_every: 0,
            threads: None,
        }
    }
}

fn is_zero(v: &u64) -> bool {
    *v == 0
}

impl RunConfig {
    /// Threads a run uses: `threads`, or the machine's cores.
    pub fn threads(&self) -> usize {
        self.threads.unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        })
    }
}

/// `[run]`'s fields.
pub const FIELDS: &[Field] = &[
    Field::new(
        "total_timesteps",
        "steps",
        Limit::Int(1, 1_000_000_000_000),
        "environment steps of the whole run, all environments together",
    ),
    Field::new(
        "checkpoint_every",
        "iterations",
        Limit::Int(1, 1 << 40),
        "write a checkpoint every this many iterations (and at the end)",
    ),
    Field::new(
        "checkpoint_every_s",
        "s",
        Limit::Real(Real::AtLeast(0.1, 1.0e9)),
        "…and whenever this many seconds passed since the last one",
    ),
    Field::new(
        "eval_every",
        "steps",
        Limit::Int(0, 1_000_000_000_000),
        "validate every this many environment steps, keeping the best policy as best.ckpt (0: never)",
    ),
    Field::new(
        "eval_episodes",
        "episodes",
        Limit::Int(1, 100_000),
        "episodes of each validation",
    ),
    Field::new(
        "keep_policy_every",
        "steps",
        Limit::Int(0, 1_000_000_000_000),
        "keep the policy every this many environment steps as policy_<step>.ckpt (0: never)",
    ),
    Field::new(
        "threads",
        "threads",
        Limit::Int(1, 1024),
        "threads of the update and of evaluations (absent: every core)",
    ),
];
