//! UAS obstacle-avoidance workbench: the experiments of Hu et al., *Obstacle Avoidance for
//! UAS in Continuous Action Space Using Deep Reinforcement Learning*, as Gymnasium-shaped
//! environments on a rapier2d world, with evaluation protocols, PPO on burn, classical
//! baselines, rerun recordings and the paper's figures.
//!
//! The layers, bottom up (each uses only the ones above it in this list):
//!
//! | module | layer |
//! | --- | --- |
//! | [`sim`] | simulation: experiments, airspace, environment, observation, reward, wrappers |
//! | [`agents`] | controllers: the `Policy` interface, classical baselines, PPO |
//! | [`protocol`] | the paper's test protocols and their metrics, for any policy |
//! | [`app`] | the application: CLI, run directories, training runs, comparisons, figures, recordings, benchmarks |
#![warn(missing_docs)]

pub mod agents;
pub mod app;
mod error;
pub mod protocol;
pub mod sim;

pub use error::{Error, Result};
