//! The checkpoint container every algorithm writes: `UASWBCK3` magic, length-prefixed
//! (u64 little-endian) sections — the trainer's state as JSON first, then the algorithm's
//! tensor records — and the CRC-32 (little-endian) of everything before it, checked before
//! anything is parsed, so a flipped bit anywhere is reported as corruption. Files of the
//! first formats (magic `UASWBCK1`, no checksum) still read. The state names its algorithm
//! and format version ([`Header`]), so a file is routed to the algorithm that wrote it.

use std::path::Path;

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::atomic::atomic_write;
use crate::error::{Error, Result};
use crate::sim::uas_env::EnvState;
use crate::sim::vec_env::{EpisodeStats, VecEnv};
use crate::sim::{Env, MadeEnv};

/// The magic of checksummed files (format 3 on).
pub const MAGIC: &[u8; 8] = b"UASWBCK3";
/// The magic of formats 1 and 2, which carry no checksum.
pub const LEGACY_MAGIC: &[u8; 8] = b"UASWBCK1";

/// Writes `sections` atomically in the container.
pub fn write(path: &Path, sections: &[&[u8]]) -> Result<()> {
    let len: usize = sections.iter().map(|s| 8 + s.len()).sum();
    let mut out = Vec::with_capacity(8 + len + 4);
    out.extend_from_slice(MAGIC);
    for section in sections {
        out.extend_from_slice(&(section.len() as u64).to_le_bytes());
        out.extend_from_slice(section);
    }
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    atomic_write(path, &out)
}

/// The `names.len()` sections of a container's bytes, checksum verified; whether the file
/// has the legacy (unchecksummed) magic. With `exact`, bytes after the last named section
/// are an error; without, only the named leading sections are read.
pub fn read<'a>(
    bytes: &'a [u8],
    names: &[&str],
    exact: bool,
) -> std::result::Result<(Vec<&'a [u8]>, bool), String> {
    let (body, legacy) = match bytes.get(..8) {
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
            (body, false)
        }
        Some(m) if m == LEGACY_MAGIC => (bytes, true),
        _ => return Err("not a workbench checkpoint (bad magic)".into()),
    };
    let mut rest = &body[8..];
    let mut out = Vec::with_capacity(names.len());
    for name in names {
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
        out.push(&rest[..len]);
        rest = &rest[len..];
    }
    if exact && !rest.is_empty() {
        return Err(format!("{} trailing bytes", rest.len()));
    }
    Ok((out, legacy))
}

/// How one algorithm lays out its checkpoints in the container (the reference's checkpoint
/// page is generated from it).
pub struct Layout {
    /// The format version it writes.
    pub format_version: u32,
    /// Its sections in order: name and content.
    pub sections: &'static [(&'static str, &'static str)],
    /// The schema of its state section (the first; it begins with [`Header`]'s fields).
    pub state: fn() -> schemars::Schema,
}

/// What every checkpoint's state says of itself.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
pub struct Header {
    /// Layout version of the algorithm's state.
    pub format_version: u32,
    /// The algorithm that wrote it (files before it was named are PPO's).
    #[serde(default = "ppo")]
    pub algorithm: String,
    /// The experiment trained.
    pub experiment: String,
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// Training seed.
    pub seed: u64,
    /// Environment steps done.
    pub global_step: u64,
}

fn ppo() -> String {
    "ppo".into()
}

/// The header of the checkpoint at `path` (checksum verified, tensors not parsed).
pub fn peek(path: &Path) -> Result<Header> {
    let fail = |m: String| Error::Checkpoint {
        path: path.to_path_buf(),
        message: m,
    };
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    // The state is the first section of every algorithm's layout.
    let (sections, _) = read(&bytes, &["state"], false).map_err(fail)?;
    serde_json::from_slice(sections[0]).map_err(|e| fail(format!("corrupt state section: {e}")))
}

/// Whether a policy trained on `trained_on` (observation `obs_dim` → action `act_dim`)
/// flies `scenario`: any experiment of the same layout does. `Ok(Some(note))` says that it
/// was trained on another experiment; a different layout is an error.
pub fn check_layout(
    trained_on: &str,
    obs_dim: usize,
    act_dim: usize,
    scenario: &crate::sim::Scenario,
) -> std::result::Result<Option<String>, String> {
    let (d, a) = (scenario.observation_dim(), scenario.action_dim());
    if (obs_dim, act_dim) != (d, a) {
        return Err(format!(
            "trained on experiment `{trained_on}` (obs {obs_dim} → act {act_dim}), whose \
             observation and action layout differs from `{}` (obs {d} → act {a})",
            scenario.name
        ));
    }
    Ok((trained_on != scenario.name).then(|| {
        format!(
            "trained on `{trained_on}`, evaluated on `{}` (the same observation and action layout)",
            scenario.name
        )
    }))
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
    /// The recent finished episodes: (return bits, length, success) — their conflict steps
    /// are not kept (only the episodes of the rollout in progress are costed).
    pub recent: Vec<(u64, u32, bool)>,
    /// A multi-agent run's episodes and rows (`envs`, `elapsed`, `returns` and `obs` are then
    /// empty).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub multi: Option<crate::sim::multi_vec_env::MultiVecEnvState>,
}

impl RolloutState {
    /// The state of `envs` between two iterations: `next_obs` is what the next policy pass
    /// reads (the normalised observations, or the raw ones for an algorithm without a
    /// normaliser), `recent` the episodes the log averages.
    pub fn capture(
        envs: &VecEnv<MadeEnv>,
        next_obs: &[f32],
        recent: &VecDeque<EpisodeStats>,
    ) -> Self {
        let n = envs.len();
        RolloutState {
            envs: (0..n).map(|i| envs.env(i).unwrapped().state()).collect(),
            elapsed: (0..n).map(|i| envs.env(i).elapsed()).collect(),
            returns: envs.episode_returns().iter().map(|r| r.to_bits()).collect(),
            obs: envs.obs.iter().map(|o| o.to_bits()).collect(),
            next_obs: next_obs.iter().map(|o| o.to_bits()).collect(),
            recent: recent
                .iter()
                .map(|e| (e.return_.to_bits(), e.length, e.success))
                .collect(),
            multi: None,
        }
    }

    /// [`RolloutState::capture`] of a multi-agent run's episodes and rows.
    pub fn capture_multi(
        envs: &crate::sim::multi_vec_env::MultiVecEnv,
        next_obs: &[f32],
        recent: &VecDeque<EpisodeStats>,
    ) -> Self {
        RolloutState {
            envs: Vec::new(),
            elapsed: Vec::new(),
            returns: Vec::new(),
            obs: Vec::new(),
            next_obs: next_obs.iter().map(|o| o.to_bits()).collect(),
            recent: recent
                .iter()
                .map(|e| (e.return_.to_bits(), e.length, e.success))
                .collect(),
            multi: Some(envs.state()),
        }
    }

    /// [`RolloutState::restore`] of a multi-agent run's episodes and rows.
    pub fn restore_multi(
        &self,
        envs: &mut crate::sim::multi_vec_env::MultiVecEnv,
    ) -> std::result::Result<(Vec<f32>, VecDeque<EpisodeStats>), String> {
        let state = self
            .multi
            .as_ref()
            .ok_or("the checkpoint's rollout is a single ownship's, the run is multi-agent")?;
        if self.next_obs.len() != envs.len() * envs.observation_dim() {
            return Err(format!(
                "rollout state of {} observation values, the run has {} rows × {}",
                self.next_obs.len(),
                envs.len(),
                envs.observation_dim()
            ));
        }
        envs.restore(state)?;
        Ok((self.next(), self.recent_episodes()))
    }

    /// The normalised observations the next policy pass reads.
    fn next(&self) -> Vec<f32> {
        self.next_obs.iter().map(|&b| f32::from_bits(b)).collect()
    }

    /// The recent finished episodes the log averages.
    fn recent_episodes(&self) -> VecDeque<EpisodeStats> {
        self.recent
            .iter()
            .map(|&(ret, length, success)| EpisodeStats {
                return_: f64::from_bits(ret),
                length,
                success,
                // Not kept: only the current rollout's episodes are costed.
                conflict_steps: 0,
            })
            .collect()
    }

    /// Puts `envs` back mid-episode as [`RolloutState::capture`] saw them; returns the next
    /// observations and the recent episodes.
    pub fn restore(
        &self,
        envs: &mut VecEnv<MadeEnv>,
    ) -> std::result::Result<(Vec<f32>, VecDeque<EpisodeStats>), String> {
        if self.multi.is_some() {
            return Err(
                "the checkpoint's rollout is a multi-agent run's, the run has one ownship".into(),
            );
        }
        let n = envs.len();
        let d = envs.observation_dim();
        if self.envs.len() != n
            || self.elapsed.len() != n
            || self.returns.len() != n
            || self.obs.len() != n * d
            || self.next_obs.len() != n * d
        {
            return Err(format!(
                "rollout state of {} environments × {} observations, the experiment has {n} × {d}",
                self.envs.len(),
                self.obs.len() / self.envs.len().max(1)
            ));
        }
        for (i, (state, &elapsed)) in self.envs.iter().zip(&self.elapsed).enumerate() {
            let env = envs.env_mut(i);
            env.unwrapped_mut().restore(state)?;
            env.set_elapsed(elapsed);
        }
        let returns: Vec<f64> = self.returns.iter().map(|&b| f64::from_bits(b)).collect();
        envs.set_episode_returns(&returns);
        envs.obs = self.obs.iter().map(|&b| f32::from_bits(b)).collect();
        Ok((self.next(), self.recent_episodes()))
    }
}
