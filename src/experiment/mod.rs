//! Experiment files: a scenario (the simulation layer's [`Scenario`]) plus the training
//! configuration — `[algorithm]` with one sub-table per algorithm, `[network]`, `[run]`,
//! `[baselines]` — composed here, above the simulation and agents layers. Files are
//! overridable field by field from the command line (`--set reward.c_g=0.01`) and
//! validated against the field table ([`fields::SECTIONS`]) before any work.
//!
//! Old files with one `[ppo]` table still load: [`legacy`] moves each old field home.

pub mod fields;
pub mod file;
pub mod legacy;
pub mod run;
mod source;

use std::sync::Arc;

use serde::Serialize;

pub use run::RunConfig;
pub use source::{BUILTIN, Source, apply_override, available, from_source, list, load, locate};

use crate::agents::{
    AlgorithmConfig, AlgorithmKind, Baselines, NetworkConfig, Networks, TrainSetup,
};
use crate::error::{Error, Result};
use crate::fields::Violation;
use crate::sim::Scenario;

/// One experiment: the scenario and how to train on it.
#[derive(Debug, Clone, PartialEq)]
pub struct Experiment {
    /// The world (every table of the file but the training ones).
    pub scenario: Arc<Scenario>,
    /// `[algorithm]`: which algorithm trains, and each algorithm's hyper-parameters.
    pub algorithm: AlgorithmConfig,
    /// `[network]`, resolved against the algorithm's default.
    pub network: Networks,
    /// `[run]`: budget, threads, checkpoints, validation.
    pub run: RunConfig,
    /// `[baselines]`: the classical baselines' tuning.
    pub baselines: Baselines,
}

/// The file form written into run directories.
#[derive(Serialize)]
struct FileForm<'a> {
    #[serde(flatten)]
    scenario: &'a Scenario,
    algorithm: &'a AlgorithmConfig,
    network: NetworkConfig,
    run: &'a RunConfig,
    baselines: &'a Baselines,
}

impl Experiment {
    /// Short name, equal to the file stem.
    pub fn name(&self) -> &str {
        &self.scenario.name
    }

    /// The algorithm a run trains with.
    pub fn kind(&self) -> AlgorithmKind {
        self.algorithm.kind
    }

    /// The resolved configuration as TOML text (written first into every run directory).
    pub fn to_toml(&self) -> String {
        let mut v = toml::Value::try_from(self.file_form()).expect("experiment serialises");
        crate::sim::scenario::random::inline(&mut v, &self.scenario.randomize);
        toml::to_string_pretty(&v).expect("experiment serialises")
    }

    fn file_form(&self) -> FileForm<'_> {
        FileForm {
            scenario: &self.scenario,
            algorithm: &self.algorithm,
            network: self.network.to_config(),
            run: &self.run,
            baselines: &self.baselines,
        }
    }

    /// What a trainer is built from.
    pub fn train_setup(&self) -> TrainSetup {
        TrainSetup {
            scenario: self.scenario.clone(),
            algorithm: self.algorithm.clone(),
            networks: self.network.clone(),
            total_timesteps: self.run.total_timesteps,
            threads: self.run.threads(),
            baselines: self.baselines.clone(),
        }
    }

    /// Every field within its limit ([`fields::SECTIONS`]), then the consistency of each
    /// part and between them.
    pub fn validate(&self) -> std::result::Result<(), Violation> {
        let root = toml::Value::try_from(self.file_form()).map_err(|e| Violation {
            field: String::new(),
            message: e.to_string(),
        })?;
        crate::fields::check(&root, fields::SECTIONS)?;
        self.scenario.check_consistency()?;
        let within = |prefix: &str, v: Violation| Violation {
            field: format!("{prefix}.{}", v.field),
            message: v.message,
        };
        // Every PPO schedule present — PPO's, and those PPO-Lagrangian's and MAPPO's tables
        // make over it — whichever trains, with the widest row its batch buffers hold.
        let d = self.scenario.observation_dim();
        let mut schedules = vec![("algorithm.ppo", self.algorithm.ppo.clone(), d)];
        if let Some(lag) = &self.algorithm.ppo_lagrangian {
            let at = "algorithm.ppo_lagrangian";
            let cfg = lag
                .schedule(&self.algorithm.ppo)
                .map_err(|v| within(at, v))?;
            schedules.push((at, cfg, d));
        }
        if let Some(mappo) = &self.algorithm.mappo {
            let at = "algorithm.mappo";
            let cfg = mappo
                .schedule(&self.algorithm.ppo)
                .map_err(|v| within(at, v))?;
            // Its critic's input rows are a second buffer, as wide as the critic reads.
            let critic = mappo
                .critic_input
                .width(d, self.scenario.global_state_dim());
            schedules.push((at, cfg, critic.max(d)));
        }
        for (at, cfg, width) in &schedules {
            cfg.check_consistency(*width).map_err(|v| within(at, v))?;
            let slots = self.scenario.intruder_slots();
            if cfg.intruder_slots.sorts() && slots < 2 {
                return Err(Violation {
                    field: format!("{at}.intruder_slots"),
                    message: format!(
                        "{} sorts intruder slots, and this experiment's observation has {slots} \
                         (it needs 2 or more)",
                        cfg.intruder_slots.name()
                    ),
                });
            }
            if cfg.intruder_features
                == crate::agents::ppo::closest_approach::IntruderFeatures::ClosestApproach
                && slots == 0
            {
                return Err(Violation {
                    field: format!("{at}.intruder_features"),
                    message: "closest_approach rewrites intruder slots, and this experiment's \
                              observation has none"
                        .into(),
                });
            }
        }
        if let Some(lag) = &self.algorithm.ppo_lagrangian {
            let max_cost = if self.scenario.safety.conflict_terminates {
                1.0
            } else {
                self.scenario.episode.max_steps as f64
            };
            lag.check(max_cost)
                .map_err(|v| within("algorithm.ppo_lagrangian", v))?;
        }
        if self.algorithm.kind == AlgorithmKind::Mappo && !self.scenario.is_multi() {
            return Err(Violation {
                field: "algorithm.kind".into(),
                message: "mappo trains multi-agent scenarios ([[aircraft]]) only: its critic \
                          reads the global state of several aircraft (use ppo for one ownship)"
                    .into(),
            });
        }
        if self.scenario.is_multi() {
            if self.algorithm.kind == AlgorithmKind::Sac {
                return Err(Violation {
                    field: "algorithm.kind".into(),
                    message: "sac does not train multi-agent scenarios ([[aircraft]]): use ppo \
                              (one policy shared by every learning aircraft)"
                        .into(),
                });
            }
            let learners = self.scenario.learner_count();
            for (at, cfg, _) in &schedules {
                if !cfg.num_envs.is_multiple_of(learners) {
                    return Err(Violation {
                        field: format!("{at}.num_envs"),
                        message: format!(
                            "{} rows do not split into episodes of {learners} learning \
                             aircraft: with [[aircraft]] num_envs counts rows, a multiple of \
                             the learners",
                            cfg.num_envs
                        ),
                    });
                }
            }
        }
        if let Some(sac) = &self.algorithm.sac {
            sac.check_consistency()
                .map_err(|v| within("algorithm.sac", v))?;
        }
        Ok(())
    }

    /// [`Experiment::validate`], reported against `origin` (the file, and the overrides).
    pub fn check(&self, origin: &str) -> Result<()> {
        self.validate().map_err(|v| Error::Invalid {
            origin: origin.to_string(),
            field: v.field,
            message: v.message,
        })
    }
}
