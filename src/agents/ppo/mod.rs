//! PPO (Schulman et al. 2017) as the paper trains it with OpenAI Baselines: separate actor
//! and critic (2×64 tanh by default, any shape through `[network]`), diagonal Gaussian policy,
//! clipped surrogate, GAE, VecNormalize-style observation and reward normalisation. The
//! paper's shape trains on a hand-derived gradient (`fused.rs`), any other through burn's
//! autodiff on the same loss (`update.rs`); rollouts and deployment run a plain-Rust forward
//! pass of the same weights.

pub mod checkpoint;
pub mod closest_approach;
pub mod config;
mod envs;
pub mod fused;
pub mod gae;
pub mod gaussian;
pub mod lagrangian;
pub mod log;
pub mod mappo;
pub mod network;
pub mod normalizer;
pub mod policy;
pub mod slots;
pub mod trainer;
pub mod update;

pub use config::PpoConfig;
pub use policy::PpoPolicy;
pub use trainer::{PpoTrainer, Timings};
