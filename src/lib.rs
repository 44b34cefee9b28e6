//! UAS obstacle-avoidance workbench: the experiments of Hu et al., *Obstacle Avoidance for
//! UAS in Continuous Action Space Using Deep Reinforcement Learning*, as Gymnasium-shaped
//! environments on a rapier2d world, with evaluation protocols and classical baselines.

pub mod airspace;
pub mod bench;
pub mod cli;
pub mod compare;
pub mod env;
pub mod error;
pub mod evaluation;
pub mod experiment;
pub mod figures;
pub mod observation;
pub mod output;
pub mod policy;
pub mod ppo;
pub mod recording;
pub mod reward;
pub mod run;
pub mod time_limit;
pub mod trained;
pub mod vec_env;

pub use error::{Error, Result};
