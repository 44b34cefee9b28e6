//! The protocol layer: the paper's test protocols (paper §4: the 160 boundary starts of the
//! static cases; 500 seeded episodes of the intruder cases) and their metrics, for any
//! [`crate::agents::Policy`].

pub mod draws;
pub mod episodes;
pub mod multi;
pub mod runner;
pub mod stats;
pub mod summary;

pub use episodes::{
    Episode, EpisodeSpec, Trajectory, boundary_starts, episodes, fly_episode, run_episode,
    validation_episodes,
};
pub use runner::{evaluate, evaluate_episodes, evaluate_until, evaluate_validation};
pub use stats::{mean_sd, wilson_interval};
pub use summary::{EpisodeMetrics, Smoothness, Spread, StepStat, Summary, percentile};
