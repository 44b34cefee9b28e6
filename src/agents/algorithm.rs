//! The `[algorithm]` table and the registry of training algorithms: `kind` names the one a
//! run trains with, and one sub-table per algorithm holds its hyper-parameters. Every
//! sub-table present is validated, whichever `kind` is, so a variant may switch algorithms
//! with `--set algorithm.kind=…`.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::agents::network::{Activation, MlpSpec, Networks};
use crate::agents::ppo::PpoConfig;
use crate::fields::{Field, Limit};
use crate::sim::Scenario;

/// Which algorithm trains.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AlgorithmKind {
    /// Proximal policy optimisation (the paper's).
    #[default]
    Ppo,
}

/// The `[algorithm]` table.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AlgorithmConfig {
    /// The algorithm a run trains with.
    pub kind: AlgorithmKind,
    /// `[algorithm.ppo]`: PPO's hyper-parameters.
    pub ppo: PpoConfig,
}

/// One entry of the registry.
pub struct Algorithm {
    /// Its `kind`.
    pub kind: AlgorithmKind,
    /// Its name in files, paths (`experiments/trained/<experiment>/<name>/…`) and tables.
    pub name: &'static str,
    /// One line for help texts and the reference.
    pub about: &'static str,
    /// The networks a file without `[network]` gets.
    pub default_networks: fn() -> Networks,
}

/// Every training algorithm. Adding one: a folder in `agents/` with its config and trainer,
/// a variant of [`AlgorithmKind`], a field of [`AlgorithmConfig`], and one entry here.
pub const ALGORITHMS: &[Algorithm] = &[Algorithm {
    kind: AlgorithmKind::Ppo,
    name: "ppo",
    about: "proximal policy optimisation (Schulman et al. 2017), as the paper trains with Baselines",
    default_networks: || Networks {
        actor: MlpSpec::uniform(2, 64, Activation::Tanh),
        critic: MlpSpec::uniform(2, 64, Activation::Tanh),
    },
}];

impl AlgorithmKind {
    /// Its registry entry.
    pub fn entry(self) -> &'static Algorithm {
        ALGORITHMS
            .iter()
            .find(|a| a.kind == self)
            .expect("every kind is registered")
    }
    /// Its name in files.
    pub fn name(self) -> &'static str {
        self.entry().name
    }
}

/// What a trainer is built from: the scenario it trains on, the algorithm's configuration,
/// the resolved networks, the step budget and the threads it may use.
#[derive(Debug, Clone)]
pub struct TrainSetup {
    /// The scenario of the training environments.
    pub scenario: Arc<Scenario>,
    /// `[algorithm]`.
    pub algorithm: AlgorithmConfig,
    /// `[network]`, resolved against the algorithm's default.
    pub networks: Networks,
    /// Environment steps of the whole run (learning-rate schedules read it).
    pub total_timesteps: u64,
    /// Threads of the update.
    pub threads: usize,
}

/// `[algorithm]`'s own field (each sub-table has its own list).
pub const FIELDS: &[Field] = &[Field::new(
    "kind",
    "-",
    Limit::Choice(&["ppo"]),
    "the algorithm a run trains with (every sub-table present is validated)",
)];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_is_registered_once_and_listed_in_the_field_table() {
        let Limit::Choice(names) = FIELDS[0].limit else {
            panic!("kind is a choice")
        };
        let registered: Vec<&str> = ALGORITHMS.iter().map(|a| a.name).collect();
        assert_eq!(names, registered.as_slice());
        for a in ALGORITHMS {
            let parsed: AlgorithmKind =
                serde_json::from_value(serde_json::Value::String(a.name.into())).unwrap();
            assert_eq!(parsed, a.kind);
        }
    }
}
