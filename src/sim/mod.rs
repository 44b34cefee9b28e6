//! The simulation layer: scenarios (the paper's cases as data), the rapier2d airspace,
//! the Gymnasium-shaped environment, its observation and reward (paper §3), the time-limit
//! wrapper and the vectorised environment. Nothing here knows about learning or files of
//! runs.

pub mod airspace;
pub mod env;
pub mod multi_env;
pub mod multi_vec_env;
pub mod observation;
pub mod reward;
pub mod scenario;
pub mod spawn;
pub mod time_limit;
pub mod uas_env;
pub mod vec_env;

use std::sync::Arc;

pub use env::{Env, StepInfo, Transition};
pub use multi_env::MultiEnv;
pub use scenario::Scenario;
pub use time_limit::TimeLimit;
pub use uas_env::{UasEnv, wrap_angle};
pub use vec_env::VecEnv;

/// The environment every consumer uses (training, evaluation, figures, benchmarks): the
/// scenario's [`UasEnv`] seeded with `seed`, capped at `episode.max_steps` by
/// [`TimeLimit`] — Gymnasium's `make`.
pub type MadeEnv = TimeLimit<UasEnv>;

/// Builds the scenario's environment (see [`MadeEnv`]).
pub fn make_env(exp: &Arc<Scenario>, seed: u64) -> MadeEnv {
    TimeLimit::new(UasEnv::new(exp.clone(), seed), exp.episode.max_steps)
}

/// A training environment: [`make_env`]'s, drawing the scenario's distributions at every
/// reset, at the curriculum's first width until the trainer says how far it has come
/// ([`VecEnv::set_training_progress`]).
pub fn make_training_env(exp: &Arc<Scenario>, seed: u64) -> MadeEnv {
    let mut env = make_env(exp, seed);
    env.unwrapped_mut().randomize(true);
    env.unwrapped_mut().set_training_progress(0.0);
    env
}
