//! Checkpoints: one file holding the trainer's state as JSON (step count, normaliser
//! statistics, RNG state and, from format 4, the environments mid-episode) and the model
//! and optimizer as burnpack records. The training log
//! is not in it: it lives in the run directory's `train_log.csv`.
//! Written atomically; a truncated, corrupt or mismatched file is a clear error.
//!
//! Layout: the container of [`crate::agents::checkpoint`] with three sections — state JSON,
//! model burnpack, optimizer burnpack. Formats 1 and 2 (no checksum) still load.

use std::path::Path;

use burn::module::{Module, Param};
use burn::prelude::*;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};

use crate::agents::checkpoint as container;
pub use crate::agents::checkpoint::RolloutState;
use crate::agents::network::Networks;
use crate::agents::nn::adam::Adam;
use crate::agents::ppo::network::{ActorCritic, Mlp3, PlainActorCritic};
use crate::agents::ppo::normalizer::{ObsNormalizer, RewardScaler};
use crate::error::{Error, Result};
use crate::sim::scenario::Scenario;

/// Bumped when the layout changes. Version 1 also embedded the training log (now ignored
/// when read); version 2 does not; version 3 adds the checksum; version 4 the rollout state
/// (a run resumed from version 1–3 starts fresh episodes); version 5 networks of any shape
/// (`networks` in the state, the model record's layers as `layers.<k>`; up to version 4
/// two tanh layers of `hidden_units`, recorded as `l1`, `l2`, `l3`); version 6 the
/// normaliser's optional stages on the intruder slots (`obs_norm.sort`,
/// `obs_norm.closest_approach`: `algorithm.ppo.intruder_slots` and `intruder_features`), so
/// that an older build refuses such a policy instead of flying it without them; version 7
/// the sort's optional `urgency` (`intruder_slots = "most_urgent_first"`), for the same
/// reason.
pub const FORMAT_VERSION: u32 = 7;
/// The container's sections, in order.
pub const SECTIONS: &[(&str, &str)] = &[
    ("state", "the trainer's state as JSON (below)"),
    (
        "model",
        "the actor, the critic (MAPPO's reads `critic_dim` values), PPO-Lagrangian's cost critic, and `log_std` as a burnpack record (burn-store), layers `layers.<k>`",
    ),
    (
        "optimizer",
        "Adam's moments and step counts as burn's own optimizer record (burnpack)",
    ),
];

/// The layout the registry documents.
pub const LAYOUT: container::Layout = container::Layout {
    format_version: FORMAT_VERSION,
    sections: SECTIONS,
    state: || schemars::schema_for!(TrainerState),
};

/// The oldest format version this build reads.
const OLDEST_READABLE: u32 = 1;

/// Everything of the trainer that is not a tensor.
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
pub struct TrainerState {
    /// Layout version of this file ([`FORMAT_VERSION`] when written).
    pub format_version: u32,
    /// The algorithm that wrote it (`ppo`, `ppo_lagrangian` or `mappo`; files before it was
    /// named are PPO's).
    #[serde(default = "ppo_name")]
    pub algorithm: String,
    /// Name of the experiment (scenario) trained.
    pub experiment: String,
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// Hidden units of each of the two tanh layers (formats 1–4; 0 from format 5).
    #[serde(default)]
    pub hidden_units: usize,
    /// Width of the critic's input where it is not the observation's (MAPPO's centralised
    /// critic: the observation then the global state, or the state alone).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_dim: Option<usize>,
    /// The networks' shapes (format 5 on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(with = "Option<serde_json::Value>")]
    pub networks: Option<Networks>,
    /// Training seed.
    pub seed: u64,
    /// PPO iterations done.
    pub iteration: usize,
    /// Environment steps done.
    pub global_step: u64,
    /// Seconds of training so far.
    pub wall_time_s: f64,
    /// Conflict steps met in training so far (absent in files written before it was
    /// counted).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub conflict_steps: Option<u64>,
    /// Observation normaliser statistics.
    #[schemars(with = "serde_json::Value")]
    pub obs_norm: ObsNormalizer,
    /// Reward scaler statistics.
    #[schemars(with = "serde_json::Value")]
    pub reward_scaler: RewardScaler,
    /// The trainer's generator (action sampling, shuffling).
    #[schemars(with = "serde_json::Value")]
    pub rng: Pcg64Mcg,
    /// The environments mid-episode (format 4 on), so that a resumed run continues bit for
    /// bit as an uninterrupted one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(with = "Option<serde_json::Value>")]
    pub rollout: Option<RolloutState>,
    /// PPO-Lagrangian's multiplier λ and its Adam state (`ppo_lagrangian` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(with = "Option<serde_json::Value>")]
    pub multiplier: Option<crate::agents::ppo::lagrangian::Multiplier>,
}

fn ppo_name() -> String {
    "ppo".into()
}

/// The model record of formats 1–4: two tanh layers per network, `l1`, `l2`, `l3`.
#[derive(Module, Debug)]
struct LegacyActorCritic {
    actor: Mlp3,
    critic: Mlp3,
    log_std: Param<Tensor<1>>,
}

impl LegacyActorCritic {
    /// The same parameters (ids kept, so the optimizer state stays attached) in today's
    /// layout.
    fn into_model(self) -> ActorCritic {
        ActorCritic {
            actor: self.actor.into_mlp(),
            critic: self.critic.into_mlp(),
            log_std: self.log_std,
            cost_critic: None,
        }
    }
}

/// A loaded checkpoint.
pub struct Checkpoint {
    /// Everything that is not a tensor.
    pub state: TrainerState,
    /// The networks.
    pub model: ActorCritic,
    /// Raw optimizer record (applied with [`Checkpoint::restore_optimizer`]).
    optimizer: Vec<u8>,
}

/// Writes a checkpoint atomically.
pub fn save(path: &Path, state: &TrainerState, model: &ActorCritic, optim: &Adam) -> Result<()> {
    let fail = |m: String| Error::Checkpoint {
        path: path.to_path_buf(),
        message: m,
    };
    let json = serde_json::to_vec(state).map_err(|e| fail(format!("serialising state: {e}")))?;
    let model_bytes = model
        .clone()
        .into_record()
        .into_bytes()
        .map_err(|e| fail(format!("serialising model: {e:?}")))?;
    let optim_bytes = optim
        .to_bytes(&model.slots())
        .map_err(|e| fail(format!("serialising optimizer: {e}")))?;
    container::write(path, &[&json, &model_bytes, &optim_bytes])
}

/// Loads a checkpoint and checks it against `exp`: same experiment name, observation and
/// action sizes, hidden width.
pub fn load(path: &Path, exp: &Scenario, device: &Device) -> Result<Checkpoint> {
    let fail = |m: String| Error::Checkpoint {
        path: path.to_path_buf(),
        message: m,
    };
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let (sections, legacy) = container::read(
        &bytes,
        &SECTIONS.iter().map(|(n, _)| *n).collect::<Vec<_>>(),
        true,
    )
    .map_err(fail)?;
    let [json, model_bytes, optim_bytes] = [sections[0], sections[1], sections[2]];
    let state: TrainerState =
        serde_json::from_slice(json).map_err(|e| fail(format!("corrupt state section: {e}")))?;
    if !(OLDEST_READABLE..=FORMAT_VERSION).contains(&state.format_version) {
        return Err(fail(format!(
            "format version {} (this build reads {OLDEST_READABLE}–{FORMAT_VERSION})",
            state.format_version
        )));
    }
    if legacy != (state.format_version < 3) {
        return Err(fail(format!(
            "format version {} does not match the file's header",
            state.format_version
        )));
    }
    let lagrangian = match state.algorithm.as_str() {
        "ppo" | "mappo" => false,
        "ppo_lagrangian" => true,
        other => return Err(fail(format!("written by `{other}`, not by PPO"))),
    };
    if (state.algorithm == "mappo") != state.critic_dim.is_some() {
        return Err(fail(format!(
            "a `{}` checkpoint {} the width of a centralised critic's input (critic_dim)",
            state.algorithm,
            if state.critic_dim.is_none() {
                "without"
            } else {
                "with"
            }
        )));
    }
    if lagrangian != state.multiplier.is_some() {
        return Err(fail(format!(
            "a `{}` checkpoint {} a Lagrange multiplier",
            state.algorithm,
            if lagrangian { "without" } else { "with" }
        )));
    }
    // Any experiment of the same observation and action layout takes the policy (the
    // caller says so when the names differ).
    container::check_layout(&state.experiment, state.obs_dim, state.act_dim, exp).map_err(fail)?;
    if state.obs_norm.stats.mean.len() != state.obs_dim {
        return Err(fail("observation normaliser has the wrong size".into()));
    }
    // The policy's stages on the intruder slots read them where they were trained to.
    state
        .obs_norm
        .check_stages(state.obs_dim, exp)
        .map_err(fail)?;
    let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(model_bytes.to_vec()))
        .map_err(|e| fail(format!("corrupt model section: {e:?}")))?;
    let model = match &state.networks {
        Some(shapes) => ActorCritic::with_critic_input(
            state.obs_dim,
            state.critic_dim.unwrap_or(state.obs_dim),
            state.act_dim,
            shapes,
            0.0,
            0, // the weights are replaced by the record
            lagrangian,
            device,
        )
        .try_load_record(record)
        .map_err(|e| fail(format!("model does not fit the stated shapes: {e:?}")))?,
        None if state.format_version < 5 && state.hidden_units > 0 => {
            let h = state.hidden_units;
            LegacyActorCritic {
                actor: Mlp3::new(state.obs_dim, h, state.act_dim, device),
                critic: Mlp3::new(state.obs_dim, h, 1, device),
                log_std: Param::from_tensor(Tensor::zeros([state.act_dim], device)),
            }
            .try_load_record(record)
            .map_err(|e| fail(format!("model does not fit the stated shapes: {e:?}")))?
            .into_model()
        }
        None => return Err(fail("the state names no network shapes".into())),
    };
    Ok(Checkpoint {
        state,
        model,
        optimizer: optim_bytes.to_vec(),
    })
}

impl Checkpoint {
    /// The saved optimizer state, on `optim`'s hyper-parameters.
    pub fn restore_optimizer(&self, optim: Adam, path: &Path) -> Result<Adam> {
        optim
            .from_bytes(&self.optimizer, &self.model.slots())
            .map_err(|e| Error::Checkpoint {
                path: path.to_path_buf(),
                message: format!("corrupt optimizer section: {e}"),
            })
    }

    /// The plain-Rust policy of this checkpoint.
    pub fn plain(&self) -> PlainActorCritic {
        PlainActorCritic::from_module(&self.model)
    }
}
