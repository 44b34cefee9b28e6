//! Soft actor-critic (Haarnoja et al. 2018, "Soft Actor-Critic Algorithms and Applications")
//! as Stable-Baselines3 and CleanRL implement it: twin Q networks with Polyak-averaged
//! targets, a tanh-squashed Gaussian actor, automatic entropy tuning towards −|A|, a replay
//! buffer, learning starts, train frequency and gradient steps per vector step, several
//! environments stepping together. The gradients come from hand-derived backward passes on
//! the fixed-order kernels (`update.rs`; any network shape), or from burn's autodiff on the
//! same losses (`autodiff.rs`, the reference they are tested against).

pub mod autodiff;
pub mod checkpoint;
pub mod config;
pub mod log;
pub mod networks;
pub mod policy;
pub mod replay;
pub mod trainer;
pub mod update;

pub use config::SacConfig;
pub use policy::SacPolicy;
pub use trainer::SacTrainer;
