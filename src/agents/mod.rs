//! The agents layer: controllers of the ownship behind one [`Policy`] interface, so that one
//! evaluation protocol runs any of them — the classical baselines (a registry, below) and
//! the training algorithms (a registry in [`algorithm`]; PPO trains on burn and deploys on a
//! plain-Rust forward pass). It knows the simulation layer only.

pub mod algorithm;
pub mod checkpoint;
pub mod log;
pub mod network;
pub mod nn;
mod orca;
pub mod ppo;
pub mod sac;
mod straight;
pub mod trainer;
mod velocity_obstacle;

pub use algorithm::{
    ALGORITHMS, AlgorithmConfig, AlgorithmKind, TrainSetup, load_policy, new_trainer,
    resume_trainer,
};
pub use network::{Activation, MlpSpec, NetworkConfig, Networks};
pub use orca::{Orca, OrcaConfig};
pub use straight::Straight;
pub use trainer::{Profile, Trainer};
pub use velocity_obstacle::{VelocityObstacle, VelocityObstacleConfig};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::sim::UasEnv;
use crate::sim::scenario::{ActionMode, Scenario};

/// The `[baselines]` table: one sub-table per tunable classical baseline.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Baselines {
    /// `[baselines.velocity_obstacle]`.
    pub velocity_obstacle: VelocityObstacleConfig,
    /// `[baselines.orca]`.
    pub orca: OrcaConfig,
}

/// `[baselines.velocity_obstacle]`'s fields.
pub const VELOCITY_OBSTACLE_FIELDS: &[crate::fields::Field] = velocity_obstacle::FIELDS;

/// `[baselines.orca]`'s fields.
pub const ORCA_FIELDS: &[crate::fields::Field] = orca::FIELDS;

/// A controller of the ownship. Actions are raw policy outputs in [-1, 1] per component
/// (heading change, then speed when the experiment has speed control); the environment
/// clips and scales them.
pub trait Policy {
    /// Name used in tables and summaries.
    fn name(&self) -> String;
    /// The controller's settings, echoed into evaluation summaries (`None`: nothing to say).
    fn settings(&self) -> Option<serde_json::Value> {
        None
    }
    /// Called before every episode with the episode's seed and whether to act with the
    /// mean or a sampled action. Deterministic controllers ignore both.
    fn begin_episode(&mut self, _seed: u64, _mode: ActionMode) {}
    /// Chooses the action for the current state. `obs` is the environment's observation;
    /// classical controllers read the ground truth through `env` instead (pass
    /// [`crate::sim::Env::unwrapped`] of a wrapped environment).
    fn act(&mut self, env: &UasEnv, obs: &[f32], action: &mut [f32]);
    /// The deterministic action for an observation alone (no ground truth, no episode
    /// state): what an exported or onboard copy of a trained policy computes. `false` (the
    /// default) for a controller that reads the environment, such as the baselines.
    fn observe_act(&mut self, _obs: &[f32], _action: &mut [f32]) -> bool {
        false
    }
    /// An independent copy for another thread, acting exactly like this one after each
    /// `begin_episode` — what lets a protocol's episodes run on several cores
    /// (the protocol layer's episode runner). `None` (the default): this policy
    /// evaluates on the calling thread only (e.g. a Python callback).
    fn fork(&self) -> Option<Box<dyn Policy + Send>> {
        None
    }
}

/// A boxed policy is a policy (as a boxed reader is a reader).
impl<P: Policy + ?Sized> Policy for Box<P> {
    fn name(&self) -> String {
        (**self).name()
    }
    fn settings(&self) -> Option<serde_json::Value> {
        (**self).settings()
    }
    fn begin_episode(&mut self, seed: u64, mode: ActionMode) {
        (**self).begin_episode(seed, mode);
    }
    fn act(&mut self, env: &UasEnv, obs: &[f32], action: &mut [f32]) {
        (**self).act(env, obs, action);
    }
    fn observe_act(&mut self, obs: &[f32], action: &mut [f32]) -> bool {
        (**self).observe_act(obs, action)
    }
    fn fork(&self) -> Option<Box<dyn Policy + Send>> {
        (**self).fork()
    }
}

/// A policy shown under another name (a trained policy named after its run).
pub struct Named {
    /// The policy.
    pub inner: Box<dyn Policy + Send>,
    /// Its name in tables and summaries.
    pub name: String,
}

impl Policy for Named {
    fn name(&self) -> String {
        self.name.clone()
    }
    fn settings(&self) -> Option<serde_json::Value> {
        self.inner.settings()
    }
    fn begin_episode(&mut self, seed: u64, mode: ActionMode) {
        self.inner.begin_episode(seed, mode);
    }
    fn act(&mut self, env: &UasEnv, obs: &[f32], action: &mut [f32]) {
        self.inner.act(env, obs, action);
    }
    fn observe_act(&mut self, obs: &[f32], action: &mut [f32]) -> bool {
        self.inner.observe_act(obs, action)
    }
    fn fork(&self) -> Option<Box<dyn Policy + Send>> {
        let inner = self.inner.fork()?;
        Some(Box::new(Named {
            inner,
            name: self.name.clone(),
        }))
    }
}

/// A classical baseline of the registry.
pub struct Baseline {
    /// Name on the command line (`--policy NAME`) and in summaries.
    pub name: &'static str,
    /// One line for help texts.
    pub about: &'static str,
    /// Builds the controller for a scenario with the file's `[baselines]` tuning.
    pub make: fn(&Scenario, &Baselines) -> Box<dyn Policy>,
}

/// Every classical baseline. Adding one: a file in this folder implementing [`Policy`], and
/// one line here.
pub const BASELINES: &[Baseline] = &[
    Baseline {
        name: "straight",
        about: "fly at the goal, ignore every hazard",
        make: |_, _| Box::new(Straight),
    },
    Baseline {
        name: "velocity_obstacle",
        about: "sampling velocity-obstacle planner over reachable velocities ([baselines.velocity_obstacle])",
        make: |scenario, tuning| {
            Box::new(VelocityObstacle::new(
                tuning.velocity_obstacle.clone(),
                scenario,
            ))
        },
    },
    Baseline {
        name: "orca",
        about: "optimal reciprocal collision avoidance, projected onto the turn limit ([baselines.orca])",
        make: |scenario, tuning| Box::new(Orca::new(tuning.orca.clone(), scenario)),
    },
];

/// The controllers of a multi-agent scenario's aircraft that are not learners, in
/// `[[aircraft]]` order (`None` for a learner), built from the registry with `tuning`.
pub fn aircraft_pilots(
    scenario: &Scenario,
    tuning: &Baselines,
) -> Vec<Option<Box<dyn Policy + Send>>> {
    scenario
        .aircraft
        .iter()
        .map(|a| {
            a.control.baseline().map(|name| {
                find_baseline(name)
                    .and_then(|b| (b.make)(scenario, tuning).fork())
                    .expect("every controller word names a registered baseline that forks")
            })
        })
        .collect()
}

/// Names of the baselines, comma-separated (for messages).
pub fn baseline_names() -> String {
    BASELINES
        .iter()
        .map(|b| b.name)
        .collect::<Vec<_>>()
        .join(", ")
}

/// The registry entry called `name`, if any.
pub fn find_baseline(name: &str) -> Option<&'static Baseline> {
    BASELINES.iter().find(|b| b.name == name)
}

/// A classical baseline by name, built for `scenario` with `tuning`.
pub fn baseline(name: &str, scenario: &Scenario, tuning: &Baselines) -> Result<Box<dyn Policy>> {
    find_baseline(name)
        .map(|b| (b.make)(scenario, tuning))
        .ok_or_else(|| {
            Error::Usage(format!(
                "unknown policy `{name}`; valid policies: {}",
                baseline_names()
            ))
        })
}
