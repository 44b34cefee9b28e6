//! PPO (Schulman et al. 2017) as the paper trains it with OpenAI Baselines: separate 2×64
//! tanh actor and critic, diagonal Gaussian policy, clipped surrogate, GAE, VecNormalize-style
//! observation and reward normalisation. Networks and optimisation on burn; rollouts and
//! deployment on a plain-Rust forward pass of the same weights.

pub mod adam;
pub mod checkpoint;
pub mod config;
pub mod fused;
pub mod gae;
pub mod gaussian;
pub mod log;
pub mod network;
pub mod normalizer;
pub mod policy;
pub mod team;
pub mod trainer;
pub mod update;

pub use config::PpoConfig;
pub use policy::PpoPolicy;
pub use trainer::{Timings, Trainer};
