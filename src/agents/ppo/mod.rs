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

use crate::agents::network::{Activation, Networks};
use crate::fields::Violation;

/// The width of the two equal tanh hidden layers of `networks`, the shape PPO trains
/// ([`check_networks`] refuses any other before a run starts).
pub fn hidden_width(networks: &Networks) -> usize {
    networks.actor.hidden[0]
}

/// Whether PPO trains `networks`: actor and critic of two equal-width tanh layers, the
/// same width for both (the shape of the hand-derived update and of checkpoint format 4).
pub fn check_networks(networks: &Networks) -> Result<(), Violation> {
    for (name, m) in [("actor", &networks.actor), ("critic", &networks.critic)] {
        let two_equal = m.hidden.len() == 2 && m.hidden[0] == m.hidden[1];
        if !two_equal || m.activation != Activation::Tanh {
            return Err(Violation {
                field: format!("network.{name}"),
                message: format!(
                    "PPO trains two equal tanh hidden layers, got {:?} {:?}",
                    m.hidden, m.activation
                ),
            });
        }
    }
    if networks.actor.hidden != networks.critic.hidden {
        return Err(Violation {
            field: "network".into(),
            message: "PPO trains actor and critic of the same width".into(),
        });
    }
    Ok(())
}
pub use policy::PpoPolicy;
pub use trainer::{PpoTrainer, Timings};
