//! Checkpoints: one file holding the trainer's state as JSON (step count, normaliser
//! statistics, RNG state and, from format 4, the environments mid-episode) and the model
//! and optimizer as burnpack records. The training log
//! is not in it: it lives in the run directory's `train_log.csv`.
//! Written atomically; a truncated, corrupt or mismatched file is a clear error.
//!
//! Layout (formats 3 and 4): `UASWBCK3` magic, three length-prefixed (u64 little-endian) sections
//! — state JSON, model burnpack, optimizer burnpack — and the CRC-32 (little-endian) of
//! everything before it, checked before anything is parsed: a flipped bit anywhere is
//! reported as corruption. Formats 1 and 2 (magic `UASWBCK1`, no checksum) still load.

use std::path::Path;

use burn::module::Module;
use burn::prelude::*;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};

use crate::agents::ppo::adam::Adam;
use crate::agents::ppo::network::{ActorCritic, PlainActorCritic};
use crate::agents::ppo::normalizer::{ObsNormalizer, RewardScaler};
use crate::atomic::atomic_write;
use crate::error::{Error, Result};
use crate::sim::scenario::Scenario;
use crate::sim::uas_env::EnvState;

const MAGIC: &[u8; 8] = b"UASWBCK3";
/// The magic of formats 1 and 2, which carry no checksum.
const LEGACY_MAGIC: &[u8; 8] = b"UASWBCK1";
/// Bumped when the layout changes. Version 1 also embedded the training log (now ignored
/// when read); version 2 does not; version 3 adds the checksum; version 4 the rollout state
/// (a run resumed from version 1–3 starts fresh episodes).
pub const FORMAT_VERSION: u32 = 4;
/// The oldest format version this build reads.
const OLDEST_READABLE: u32 = 1;

/// Everything of the trainer that is not a tensor.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainerState {
    /// Layout version of this file ([`FORMAT_VERSION`] when written).
    pub format_version: u32,
    /// Name of the experiment (scenario) trained.
    pub experiment: String,
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// Hidden units per layer.
    pub hidden_units: usize,
    /// Training seed.
    pub seed: u64,
    /// PPO iterations done.
    pub iteration: usize,
    /// Environment steps done.
    pub global_step: u64,
    /// Seconds of training so far.
    pub wall_time_s: f64,
    /// Observation normaliser statistics.
    pub obs_norm: ObsNormalizer,
    /// Reward scaler statistics.
    pub reward_scaler: RewardScaler,
    /// The trainer's generator (action sampling, shuffling).
    pub rng: Pcg64Mcg,
    /// The environments mid-episode (format 4 on), so that a resumed run continues bit for
    /// bit as an uninterrupted one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rollout: Option<RolloutState>,
}

/// The rollout between two iterations: every environment's episode, the observations the
/// next step starts from and the episodes the log averages. Floats as their bits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RolloutState {
    /// Each environment's episode.
    pub envs: Vec<EnvState>,
    /// Steps of each environment's episode (the time limit's count).
    pub elapsed: Vec<u32>,
    /// Each episode's running return (f64 bits).
    pub returns: Vec<u64>,
    /// The raw current observations, `num_envs × obs_dim` (f32 bits).
    pub obs: Vec<u32>,
    /// The same, normalised: what the next step's policy pass reads (f32 bits).
    pub next_obs: Vec<u32>,
    /// The recent finished episodes: (return bits, length, success).
    pub recent: Vec<(u64, u32, bool)>,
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
    let mut out = Vec::with_capacity(8 + 24 + json.len() + model_bytes.len() + optim_bytes.len());
    out.extend_from_slice(MAGIC);
    for section in [&json[..], &model_bytes[..], &optim_bytes[..]] {
        out.extend_from_slice(&(section.len() as u64).to_le_bytes());
        out.extend_from_slice(section);
    }
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    atomic_write(path, &out)
}

fn sections(bytes: &[u8]) -> std::result::Result<[&[u8]; 3], String> {
    let body = match bytes.get(..8) {
        Some(m) if m == MAGIC => {
            if bytes.len() < 12 {
                return Err("truncated before its checksum".into());
            }
            let (body, crc) = bytes.split_at(bytes.len() - 4);
            let stored = u32::from_le_bytes(crc.try_into().expect("4 bytes"));
            if crc32fast::hash(body) != stored {
                return Err(
                    "checksum mismatch: the file is corrupt (changed or truncated after it was written)"
                        .into(),
                );
            }
            body
        }
        Some(m) if m == LEGACY_MAGIC => bytes,
        _ => return Err("not a workbench checkpoint (bad magic)".into()),
    };
    let mut rest = &body[8..];
    let mut out: [&[u8]; 3] = [&[]; 3];
    for (k, name) in ["state", "model", "optimizer"].iter().enumerate() {
        if rest.len() < 8 {
            return Err(format!("truncated before the {name} section"));
        }
        let len = u64::from_le_bytes(rest[..8].try_into().expect("8 bytes")) as usize;
        rest = &rest[8..];
        if rest.len() < len {
            return Err(format!(
                "truncated {name} section ({} of {len} bytes)",
                rest.len()
            ));
        }
        out[k] = &rest[..len];
        rest = &rest[len..];
    }
    if !rest.is_empty() {
        return Err(format!("{} trailing bytes", rest.len()));
    }
    Ok(out)
}

/// Loads a checkpoint and checks it against `exp`: same experiment name, observation and
/// action sizes, hidden width.
pub fn load(path: &Path, exp: &Scenario, device: &Device) -> Result<Checkpoint> {
    let fail = |m: String| Error::Checkpoint {
        path: path.to_path_buf(),
        message: m,
    };
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let [json, model_bytes, optim_bytes] = sections(&bytes).map_err(fail)?;
    let state: TrainerState =
        serde_json::from_slice(json).map_err(|e| fail(format!("corrupt state section: {e}")))?;
    if !(OLDEST_READABLE..=FORMAT_VERSION).contains(&state.format_version) {
        return Err(fail(format!(
            "format version {} (this build reads {OLDEST_READABLE}–{FORMAT_VERSION})",
            state.format_version
        )));
    }
    if (&bytes[..8] == LEGACY_MAGIC) != (state.format_version < 3) {
        return Err(fail(format!(
            "format version {} does not match the file's header",
            state.format_version
        )));
    }
    if state.experiment != exp.name {
        return Err(fail(format!(
            "trained on experiment `{}`, not `{}`",
            state.experiment, exp.name
        )));
    }
    if state.obs_dim != exp.observation_dim() || state.act_dim != exp.action_dim() {
        return Err(fail(format!(
            "network shapes obs {} → act {} do not match `{}` (obs {} → act {})",
            state.obs_dim,
            state.act_dim,
            exp.name,
            exp.observation_dim(),
            exp.action_dim()
        )));
    }
    if state.obs_norm.stats.mean.len() != state.obs_dim {
        return Err(fail("observation normaliser has the wrong size".into()));
    }
    let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(model_bytes.to_vec()))
        .map_err(|e| fail(format!("corrupt model section: {e:?}")))?;
    let model = ActorCritic::new(
        state.obs_dim,
        state.act_dim,
        state.hidden_units,
        0.0,
        0, // the weights are replaced by the record
        device,
    )
    .try_load_record(record)
    .map_err(|e| fail(format!("model does not fit the stated shapes: {e:?}")))?;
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
