//! The `[algorithm]` table and the registry of training algorithms: `kind` names the one a
//! run trains with, and one sub-table per algorithm holds its hyper-parameters. Every
//! sub-table present is validated, whichever `kind` is, so a variant may switch algorithms
//! with `--set algorithm.kind=…`.

use std::path::Path;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::agents::checkpoint::{self, Header};
use crate::agents::log::Metric;
use crate::agents::network::{Activation, MlpSpec, Networks};
use crate::agents::ppo::PpoConfig;
use crate::agents::ppo::lagrangian::LagrangianConfig;
use crate::agents::ppo::mappo::MappoConfig;
use crate::agents::sac::SacConfig;
use crate::agents::{Policy, Trainer};
use crate::error::{Error, Result};
use crate::fields::{Field, Limit};
use crate::sim::Scenario;

/// Which algorithm trains.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum AlgorithmKind {
    /// Proximal policy optimisation (the paper's).
    #[default]
    Ppo,
    /// Soft actor-critic.
    Sac,
    /// PPO with a cost critic and a Lagrange multiplier on the conflict cost.
    PpoLagrangian,
    /// Multi-agent PPO: the shared policy with a centralised critic on the global state.
    Mappo,
}

/// The `[algorithm]` table.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AlgorithmConfig {
    /// The algorithm a run trains with.
    pub kind: AlgorithmKind,
    /// `[algorithm.ppo]`: PPO's hyper-parameters.
    pub ppo: PpoConfig,
    /// `[algorithm.sac]`: SAC's hyper-parameters (present whenever `kind = "sac"`: a file
    /// without the table gets the defaults).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sac: Option<SacConfig>,
    /// `[algorithm.ppo_lagrangian]`: PPO-Lagrangian's own fields and the `[algorithm.ppo]`
    /// fields it overrides (present whenever `kind = "ppo_lagrangian"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ppo_lagrangian: Option<LagrangianConfig>,
    /// `[algorithm.mappo]`: MAPPO's own field and the `[algorithm.ppo]` fields it overrides
    /// (present whenever `kind = "mappo"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mappo: Option<MappoConfig>,
}

impl AlgorithmConfig {
    /// SAC's schedule: the file's `[algorithm.sac]`, or the defaults.
    pub fn sac(&self) -> SacConfig {
        self.sac.clone().unwrap_or_default()
    }

    /// The table with the sub-table of the algorithm it trains with present (a resolved
    /// experiment shows every value it trains with).
    pub fn resolved(mut self) -> Self {
        if self.kind == AlgorithmKind::Sac && self.sac.is_none() {
            self.sac = Some(SacConfig::default());
        }
        if self.kind == AlgorithmKind::PpoLagrangian && self.ppo_lagrangian.is_none() {
            self.ppo_lagrangian = Some(LagrangianConfig::default());
        }
        if self.kind == AlgorithmKind::Mappo && self.mappo.is_none() {
            self.mappo = Some(MappoConfig::default());
        }
        self
    }

    /// MAPPO's own table when it trains (`None` for any other algorithm).
    pub fn mappo(&self) -> Option<MappoConfig> {
        (self.kind == AlgorithmKind::Mappo).then(|| self.mappo.clone().unwrap_or_default())
    }

    /// PPO's schedule and, for PPO-Lagrangian, its own fields: `[algorithm.ppo]` with the
    /// PPO fields `[algorithm.ppo_lagrangian]` (or `[algorithm.mappo]`) overrides
    /// (validated with the experiment).
    pub fn ppo_schedule(&self) -> (PpoConfig, Option<LagrangianConfig>) {
        match self.kind {
            AlgorithmKind::PpoLagrangian => {
                let lag = self.ppo_lagrangian.clone().unwrap_or_default();
                let cfg = lag
                    .schedule(&self.ppo)
                    .expect("a validated experiment's PPO-Lagrangian schedule");
                (cfg, Some(lag))
            }
            AlgorithmKind::Mappo => {
                let cfg = self
                    .mappo
                    .clone()
                    .unwrap_or_default()
                    .schedule(&self.ppo)
                    .expect("a validated experiment's MAPPO schedule");
                (cfg, None)
            }
            _ => (self.ppo.clone(), None),
        }
    }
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
    /// Its own log columns (after the core ones).
    pub metrics: fn() -> &'static [Metric],
    /// A fresh run (refused before any work when the machine cannot hold it).
    pub train: fn(&TrainSetup, u64) -> Result<Box<dyn Trainer>>,
    /// The run saved in a checkpoint of this algorithm, continued.
    pub resume: fn(&TrainSetup, &Path) -> Result<Box<dyn Trainer>>,
    /// How its checkpoints are laid out.
    pub checkpoint: crate::agents::checkpoint::Layout,
    /// The policy of a checkpoint of this algorithm, checked against a scenario.
    pub load_policy: fn(&Path, &Scenario) -> Result<Box<dyn Policy + Send>>,
}

// The PPO family (PPO, PPO-Lagrangian, MAPPO) shares one trainer, one checkpoint layout and
// one deployed policy: `PpoTrainer` reads which one from the setup's `[algorithm]`.

/// The paper's networks: two tanh layers of 64 in each.
fn ppo_networks() -> Networks {
    crate::agents::ppo::network::ActorCritic::two_tanh(64)
}
fn ppo_train(setup: &TrainSetup, seed: u64) -> Result<Box<dyn Trainer>> {
    Ok(Box::new(crate::agents::ppo::PpoTrainer::new(setup, seed)))
}
fn ppo_resume(setup: &TrainSetup, path: &Path) -> Result<Box<dyn Trainer>> {
    Ok(Box::new(crate::agents::ppo::PpoTrainer::resume(
        setup, path,
    )?))
}
fn ppo_load_policy(path: &Path, scenario: &Scenario) -> Result<Box<dyn Policy + Send>> {
    Ok(Box::new(crate::agents::ppo::PpoPolicy::load(
        path, scenario,
    )?))
}

/// Every training algorithm. Adding one: a folder in `agents/` with its config and trainer,
/// a variant of [`AlgorithmKind`], a field of [`AlgorithmConfig`], and one entry here.
pub const ALGORITHMS: &[Algorithm] = &[
    Algorithm {
        kind: AlgorithmKind::Ppo,
        name: "ppo",
        about: "proximal policy optimisation (Schulman et al. 2017), as the paper trains with Baselines",
        default_networks: ppo_networks,
        metrics: || crate::agents::ppo::log::METRICS,
        checkpoint: crate::agents::ppo::checkpoint::LAYOUT,
        train: ppo_train,
        resume: ppo_resume,
        load_policy: ppo_load_policy,
    },
    Algorithm {
        kind: AlgorithmKind::Sac,
        name: "sac",
        about: "soft actor-critic (Haarnoja et al. 2018), as Stable-Baselines3 and CleanRL implement it",
        default_networks: || Networks {
            actor: MlpSpec::uniform(2, 256, Activation::Relu),
            critic: MlpSpec::uniform(2, 256, Activation::Relu),
        },
        metrics: || crate::agents::sac::log::METRICS,
        checkpoint: crate::agents::sac::checkpoint::LAYOUT,
        train: |setup, seed| Ok(Box::new(crate::agents::sac::SacTrainer::new(setup, seed)?)),
        resume: |setup, path| {
            Ok(Box::new(crate::agents::sac::SacTrainer::resume(
                setup, path,
            )?))
        },
        load_policy: |path, scenario| {
            Ok(Box::new(crate::agents::sac::SacPolicy::load(
                path, scenario,
            )?))
        },
    },
    Algorithm {
        kind: AlgorithmKind::PpoLagrangian,
        name: "ppo_lagrangian",
        about: "PPO-Lagrangian (Ray, Achiam & Amodei 2019; OmniSafe's PPOLag): PPO with a cost critic and a Lagrange multiplier on the conflict cost",
        default_networks: ppo_networks,
        metrics: crate::agents::ppo::lagrangian::metrics,
        checkpoint: crate::agents::ppo::checkpoint::LAYOUT,
        train: ppo_train,
        resume: ppo_resume,
        load_policy: ppo_load_policy,
    },
    Algorithm {
        kind: AlgorithmKind::Mappo,
        name: "mappo",
        about: "MAPPO (Yu et al. 2022): the shared multi-agent policy with a centralised critic on the global state (multi-agent scenarios only)",
        default_networks: ppo_networks,
        metrics: || crate::agents::ppo::log::METRICS,
        checkpoint: crate::agents::ppo::checkpoint::LAYOUT,
        train: ppo_train,
        resume: ppo_resume,
        load_policy: ppo_load_policy,
    },
];

/// The registry entry called `name` (as checkpoints and paths name algorithms).
pub fn by_name(name: &str) -> Option<&'static Algorithm> {
    ALGORITHMS.iter().find(|a| a.name == name)
}

/// A fresh run of `setup`'s algorithm.
pub fn new_trainer(setup: &TrainSetup, seed: u64) -> Result<Box<dyn Trainer>> {
    (setup.algorithm.kind.entry().train)(setup, seed)
}

/// Continues the run saved at `path`, which `setup`'s algorithm must have written.
pub fn resume_trainer(setup: &TrainSetup, path: &Path) -> Result<Box<dyn Trainer>> {
    let header = checkpoint::peek(path)?;
    let kind = setup.algorithm.kind.entry();
    if header.algorithm != kind.name {
        return Err(Error::Checkpoint {
            path: path.to_path_buf(),
            message: format!(
                "written by `{}`, and the experiment trains with `{}` (algorithm.kind)",
                header.algorithm, kind.name
            ),
        });
    }
    (kind.resume)(setup, path)
}

/// The policy of the checkpoint at `path`, by the algorithm that wrote it, checked against
/// `scenario`; with its header, and a note when it was trained on another experiment of the
/// same layout.
pub fn load_policy(
    path: &Path,
    scenario: &Scenario,
) -> Result<(Box<dyn Policy + Send>, Header, Option<String>)> {
    let header = checkpoint::peek(path)?;
    let fail = |message: String| Error::Checkpoint {
        path: path.to_path_buf(),
        message,
    };
    let entry = by_name(&header.algorithm).ok_or_else(|| {
        fail(format!(
            "written by `{}`, an algorithm this build does not have ({})",
            header.algorithm,
            ALGORITHMS
                .iter()
                .map(|a| a.name)
                .collect::<Vec<_>>()
                .join(", ")
        ))
    })?;
    let note =
        checkpoint::check_layout(&header.experiment, header.obs_dim, header.act_dim, scenario)
            .map_err(fail)?;
    let policy = (entry.load_policy)(path, scenario)?;
    Ok((policy, header, note))
}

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
    /// `[baselines]`: the tuning of the controllers that fly a multi-agent scenario's
    /// aircraft that are not learners.
    pub baselines: crate::agents::Baselines,
}

/// `[algorithm]`'s own field (each sub-table has its own list).
pub const FIELDS: &[Field] = &[Field::new(
    "kind",
    "-",
    Limit::Choice(&["ppo", "sac", "ppo_lagrangian", "mappo"]),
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
