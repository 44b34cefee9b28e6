//! Policies behind one interface, so that one evaluation protocol runs any of them.

mod straight;
mod velocity_obstacle;

pub use straight::Straight;
pub use velocity_obstacle::{VelocityObstacle, VelocityObstacleConfig};

use crate::env::UasEnv;
use crate::error::{Error, Result};
use crate::experiment::{ActionMode, Experiment};

/// A controller of the ownship. Actions are raw policy outputs in [-1, 1] per component
/// (heading change, then speed when the experiment has speed control); the environment
/// clips and scales them.
pub trait Policy {
    /// Name used in tables and summaries.
    fn name(&self) -> String;
    /// Called before every episode with the episode's seed and whether to act with the
    /// mean or a sampled action. Deterministic controllers ignore both.
    fn begin_episode(&mut self, _seed: u64, _mode: ActionMode) {}
    /// Chooses the action for the current state. `obs` is the environment's observation;
    /// classical controllers read the ground truth through `env` instead.
    fn act(&mut self, env: &UasEnv, obs: &[f32], action: &mut [f32]);
}

/// Names of the built-in classical policies.
pub const BASELINES: &[&str] = &["straight", "orca"];

/// A classical baseline by name.
pub fn baseline(name: &str, exp: &Experiment) -> Result<Box<dyn Policy>> {
    match name {
        "straight" => Ok(Box::new(Straight)),
        "orca" => Ok(Box::new(VelocityObstacle::new(
            VelocityObstacleConfig::default(),
            exp,
        ))),
        other => Err(Error::Usage(format!(
            "unknown policy `{other}`; valid policies: {}",
            BASELINES.join(", ")
        ))),
    }
}
