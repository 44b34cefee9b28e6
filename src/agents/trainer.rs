//! The trainer interface: what the train loop, resume, `--continue`, the figures, the
//! recordings, compare, `bench train`, `export` and the Python binding ask of any training
//! algorithm. Each algorithm's trainer implements [`Trainer`]; the registry
//! ([`crate::agents::ALGORITHMS`]) builds and resumes them.

use std::path::Path;
use std::time::Duration;

use crate::agents::Policy;
use crate::agents::log::{LogRow, Metric};
use crate::error::Result;

/// A training run in progress.
pub trait Trainer: Send {
    /// Runs one iteration (PPO: a rollout and its update) and returns its log row: the core
    /// metrics, then the algorithm's own ([`Trainer::metrics`]).
    fn iterate(&mut self) -> Result<LogRow>;
    /// The algorithm's own log columns, after the core ones.
    fn metrics(&self) -> &'static [Metric];
    /// Training seed.
    fn seed(&self) -> u64;
    /// Iterations done.
    fn iteration(&self) -> usize;
    /// Environment steps done, all environments together.
    fn global_step(&self) -> u64;
    /// Environment steps of the whole run.
    fn total_timesteps(&self) -> u64;
    /// Whether the step budget is spent.
    fn done(&self) -> bool {
        self.global_step() >= self.total_timesteps()
    }
    /// Seconds of training, earlier sessions included.
    fn wall_time_s(&self) -> f64;
    /// Writes a checkpoint atomically: everything a resume needs to continue bit for bit.
    fn save(&self, path: &Path) -> Result<()>;
    /// Writes the policy-only form of a checkpoint (`best.ckpt`): what evaluation, export
    /// and loading need, without what only a resume needs when that is large (SAC's replay
    /// buffer). By default the whole checkpoint.
    fn save_policy(&self, path: &Path) -> Result<()> {
        self.save(path)
    }
    /// The policy trained so far, for evaluation.
    fn policy(&self) -> Box<dyn Policy + Send>;
    /// Where the time went since the last [`Trainer::reset_profile`] (for `bench train`).
    fn profile(&self) -> Profile;
    /// Starts the profile afresh.
    fn reset_profile(&mut self);
}

/// Where a trainer's time goes.
#[derive(Debug, Clone, Default)]
pub struct Profile {
    /// The schedule in words (`32 envs, batch 8192, minibatch 1024, 10 epochs`).
    pub schedule: String,
    /// Threads of the update.
    pub threads: usize,
    /// Stepping the environments.
    pub env: Duration,
    /// Policy passes of the rollout, action sampling, bookkeeping.
    pub inference: Duration,
    /// The learning updates.
    pub update: Duration,
    /// Rollout decisions made.
    pub decisions: u64,
    /// Units of update work (PPO: samples × epochs).
    pub update_units: u64,
    /// What one unit is (`sample per epoch`).
    pub update_unit: &'static str,
    /// The update's phases, in order, with what each covers.
    pub phases: Vec<(&'static str, Duration)>,
    /// Floating-point operations of the matrix products of one update unit, where the
    /// trainer counts them (SAC's gradient step).
    pub flops_per_unit: Option<f64>,
    /// What the trainer holds in memory besides its networks, in words (SAC's replay
    /// buffer).
    pub memory: Option<String>,
}
