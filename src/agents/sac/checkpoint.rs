//! SAC's checkpoints: the container of [`crate::agents::checkpoint`] with five sections —
//! the trainer's state as JSON, the networks as a burnpack record ([`SacModel`]) and the three
//! optimizers as burn optimizer records — and, for a resumable checkpoint, the replay buffer
//! in a file of its own beside it (`<checkpoint>.replay-<step>`, named and checksummed in the
//! state; `replay.rs`). The policy-only form (`best.ckpt`, shipped runs) names no buffer.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::prelude::*;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};

use crate::agents::checkpoint::{self as container, RolloutState};
use crate::agents::network::Networks;
use crate::agents::sac::networks::{SacModel, SacParams};
use crate::agents::sac::policy::SacPolicy;
use crate::agents::sac::update::Optimizers;
use crate::error::{Error, Result};
use crate::sim::scenario::Scenario;

/// Bumped when the layout changes.
pub const FORMAT_VERSION: u32 = 1;

/// The container's sections, in order.
pub const SECTIONS: &[(&str, &str)] = &[
    ("state", "the trainer's state as JSON (below)"),
    (
        "model",
        "the actor, both critics, their targets and log α as a burnpack record (burn-store)",
    ),
    (
        "actor_optimizer",
        "the actor's Adam moments and step count as burn's optimizer record (burnpack)",
    ),
    (
        "critic_optimizer",
        "the critics' Adam state (Q1's tensors, then Q2's), same form",
    ),
    ("alpha_optimizer", "log α's Adam state, same form"),
];

/// The layout the registry documents.
pub const LAYOUT: container::Layout = container::Layout {
    format_version: FORMAT_VERSION,
    sections: SECTIONS,
    state: || schemars::schema_for!(SacState),
};

/// Which replay file a resumable checkpoint continues with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ReplayRef {
    /// Its file name, in the checkpoint's folder.
    pub file: String,
    /// Transitions it holds.
    pub rows: usize,
    /// CRC-32 of the whole file.
    pub crc32: u32,
}

/// Everything of the trainer that is not a tensor.
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
pub struct SacState {
    /// Layout version of this file ([`FORMAT_VERSION`] when written).
    pub format_version: u32,
    /// `sac`.
    pub algorithm: String,
    /// Name of the experiment (scenario) trained.
    pub experiment: String,
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// The networks' shapes.
    #[schemars(with = "serde_json::Value")]
    pub networks: Networks,
    /// The actor's log-std clamp `[min, max]` (what a loaded policy samples with).
    pub log_std_clamp: [f32; 2],
    /// Training seed.
    pub seed: u64,
    /// Iterations done.
    pub iteration: usize,
    /// Environment steps done.
    pub global_step: u64,
    /// Gradient steps done.
    pub gradient_steps: u64,
    /// Seconds of training so far.
    pub wall_time_s: f64,
    /// Conflict steps met in training so far.
    pub conflict_steps: Option<u64>,
    /// The trainer's generator (actions, batches, draws).
    #[schemars(with = "serde_json::Value")]
    pub rng: Pcg64Mcg,
    /// The environments mid-episode.
    #[schemars(with = "serde_json::Value")]
    pub rollout: RolloutState,
    /// The replay buffer a resume continues with (absent in the policy-only form).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replay: Option<ReplayRef>,
}

/// A loaded checkpoint.
pub struct Checkpoint {
    /// Everything that is not a tensor.
    pub state: SacState,
    /// The networks.
    pub params: SacParams,
    /// The optimizers.
    pub optim: Optimizers,
}

impl Checkpoint {
    /// The trained policy.
    pub fn policy(&self) -> SacPolicy {
        let [lo, hi] = self.state.log_std_clamp;
        SacPolicy::new(
            &self.params.actor,
            self.state.networks.actor.activation,
            lo,
            hi,
        )
    }
}

/// The replay file of checkpoint `path` at `step`.
pub fn replay_path(path: &Path, step: u64) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!("{name}.replay-{step}"))
}

/// Writes a checkpoint atomically.
pub fn save(path: &Path, state: &SacState, params: &SacParams, optim: &Optimizers) -> Result<()> {
    let fail = |m: String| Error::Checkpoint {
        path: path.to_path_buf(),
        message: m,
    };
    let json = serde_json::to_vec(state).map_err(|e| fail(format!("serialising state: {e}")))?;
    let model = SacModel::from_params(params, &state.networks, &Device::flex());
    let opt = |a: &crate::agents::nn::adam::Adam, slots: Vec<crate::agents::nn::adam::Slot>| {
        a.to_bytes(&slots)
            .map_err(|e| fail(format!("serialising an optimizer: {e}")))
    };
    let actor = opt(&optim.actor, model.actor_slots())?;
    let critic = opt(&optim.critic, model.critic_slots())?;
    let alpha = opt(&optim.alpha, model.alpha_slots())?;
    let model_bytes = model
        .into_record()
        .into_bytes()
        .map_err(|e| fail(format!("serialising the model: {e:?}")))?;
    container::write(path, &[&json, &model_bytes, &actor, &critic, &alpha])
}

/// Loads a checkpoint and checks it against `exp` (any experiment of the same observation
/// and action layout); the optimizers get ε = `adam_eps`.
pub fn load_with(path: &Path, exp: &Scenario, adam_eps: f64) -> Result<Checkpoint> {
    let fail = |m: String| Error::Checkpoint {
        path: path.to_path_buf(),
        message: m,
    };
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let names: Vec<&str> = SECTIONS.iter().map(|(n, _)| *n).collect();
    let (s, legacy) = container::read(&bytes, &names, true).map_err(fail)?;
    if legacy {
        return Err(fail("SAC checkpoints are checksummed (bad magic)".into()));
    }
    let state: SacState =
        serde_json::from_slice(s[0]).map_err(|e| fail(format!("corrupt state section: {e}")))?;
    if state.algorithm != "sac" {
        return Err(fail(format!(
            "written by `{}`, not by SAC",
            state.algorithm
        )));
    }
    if state.format_version != FORMAT_VERSION {
        return Err(fail(format!(
            "format version {} (this build reads {FORMAT_VERSION})",
            state.format_version
        )));
    }
    container::check_layout(&state.experiment, state.obs_dim, state.act_dim, exp).map_err(fail)?;
    let device = Device::flex();
    let skeleton = SacParams::new(
        state.obs_dim,
        state.act_dim,
        &state.networks,
        1.0,
        &mut Pcg64Mcg::seed_from_u64(0),
    );
    let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(s[1].to_vec()))
        .map_err(|e| fail(format!("corrupt model section: {e:?}")))?;
    let model = SacModel::from_params(&skeleton, &state.networks, &device)
        .try_load_record(record)
        .map_err(|e| fail(format!("model does not fit the stated shapes: {e:?}")))?;
    let adam = |bytes: &[u8], slots: Vec<crate::agents::nn::adam::Slot>, what: &str| {
        crate::agents::nn::adam::Adam::new(adam_eps as f32)
            .from_bytes(bytes, &slots)
            .map_err(|e| fail(format!("corrupt {what} section: {e}")))
    };
    let optim = Optimizers {
        actor: adam(s[2], model.actor_slots(), "actor_optimizer")?,
        critic: adam(s[3], model.critic_slots(), "critic_optimizer")?,
        alpha: adam(s[4], model.alpha_slots(), "alpha_optimizer")?,
    };
    Ok(Checkpoint {
        params: model.params(),
        state,
        optim,
    })
}

/// [`load_with`] for evaluation (the optimizers' ε does not matter there).
pub fn load(path: &Path, exp: &Scenario) -> Result<Checkpoint> {
    load_with(path, exp, 1e-8)
}
