//! SAC's replay buffer (SB3's `ReplayBuffer` with `handle_timeout_termination`: a time
//! limit is not a termination, so a truncated transition still bootstraps from its final
//! observation): a ring of the last `capacity` transitions, sampled uniformly with
//! replacement. It grows as transitions arrive (memory is that of the rows held), and is
//! saved beside the checkpoint in a file of its own (`<checkpoint>.replay-<step>`), so
//! that a checkpoint stays small and shipped runs leave the buffer out.

use std::path::Path;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::agents::checkpoint as container;
use crate::agents::sac::update::Batch;
use crate::error::{Error, Result};

/// The buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<u8>,
    /// Where the next transition goes once the buffer is full.
    cursor: usize,
}

/// The replay file's header section.
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ReplayHeader {
    /// Layout version ([`REPLAY_FORMAT`]).
    pub format_version: u32,
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// Transitions the buffer holds at most.
    pub capacity: usize,
    /// Transitions held.
    pub rows: usize,
    /// Where the next transition goes once full.
    pub cursor: usize,
}

/// The replay file's layout version.
pub const REPLAY_FORMAT: u32 = 1;

/// The replay file's sections after the header: name and content.
pub const REPLAY_SECTIONS: &[(&str, &str)] = &[
    ("header", "the buffer's shape and ring position as JSON"),
    ("obs", "observations, rows × obs_dim f32, little-endian"),
    (
        "next_obs",
        "next observations (the final one where an episode ended), same layout",
    ),
    (
        "actions",
        "actions taken (squashed, in [−1, 1]), rows × act_dim f32",
    ),
    ("rewards", "rewards, rows f32"),
    (
        "terminated",
        "1 where the episode terminated at the step (no bootstrap), rows bytes",
    ),
];

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn f32s(b: &[u8], what: &str) -> std::result::Result<Vec<f32>, String> {
    if !b.len().is_multiple_of(4) {
        return Err(format!("the {what} section is not a whole number of f32"));
    }
    Ok(b.chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect())
}

impl ReplayBuffer {
    /// An empty buffer of `capacity` transitions.
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize) -> Self {
        ReplayBuffer {
            obs_dim,
            act_dim,
            capacity,
            obs: Vec::new(),
            next_obs: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            terminated: Vec::new(),
            cursor: 0,
        }
    }

    /// Transitions held.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// None held.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Stores one transition, overwriting the oldest once full.
    pub fn push(
        &mut self,
        obs: &[f32],
        action: &[f32],
        reward: f32,
        next_obs: &[f32],
        terminated: bool,
    ) {
        let (d, a) = (self.obs_dim, self.act_dim);
        debug_assert!(obs.len() == d && next_obs.len() == d && action.len() == a);
        if self.len() < self.capacity {
            self.obs.extend_from_slice(obs);
            self.next_obs.extend_from_slice(next_obs);
            self.actions.extend_from_slice(action);
            self.rewards.push(reward);
            self.terminated.push(terminated as u8);
            return;
        }
        let i = self.cursor;
        self.obs[i * d..(i + 1) * d].copy_from_slice(obs);
        self.next_obs[i * d..(i + 1) * d].copy_from_slice(next_obs);
        self.actions[i * a..(i + 1) * a].copy_from_slice(action);
        self.rewards[i] = reward;
        self.terminated[i] = terminated as u8;
        self.cursor = (i + 1) % self.capacity;
    }

    /// `m` transitions drawn uniformly with replacement from `rng` into `batch` (its buffers
    /// reused).
    pub fn sample(&self, m: usize, rng: &mut impl Rng, batch: &mut Batch) {
        let (d, a, n) = (self.obs_dim, self.act_dim, self.len());
        assert!(n > 0, "sampling an empty replay buffer");
        batch.obs_dim = d;
        batch.act_dim = a;
        for v in [
            &mut batch.obs,
            &mut batch.next_obs,
            &mut batch.actions,
            &mut batch.rewards,
            &mut batch.terminated,
        ] {
            v.clear();
        }
        for _ in 0..m {
            let i = rng.random_range(0..n);
            batch.obs.extend_from_slice(&self.obs[i * d..(i + 1) * d]);
            batch
                .next_obs
                .extend_from_slice(&self.next_obs[i * d..(i + 1) * d]);
            batch
                .actions
                .extend_from_slice(&self.actions[i * a..(i + 1) * a]);
            batch.rewards.push(self.rewards[i]);
            batch.terminated.push(f32::from(self.terminated[i]));
        }
    }

    /// Writes the buffer to `path` atomically (the checkpoint container: sections
    /// [`REPLAY_SECTIONS`] and a CRC-32); returns the checksum the checkpoint records.
    pub fn save(&self, path: &Path) -> Result<u32> {
        let header = ReplayHeader {
            format_version: REPLAY_FORMAT,
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            capacity: self.capacity,
            rows: self.len(),
            cursor: self.cursor,
        };
        let json = serde_json::to_vec(&header).expect("the header serialises");
        let sections = [
            json,
            f32_bytes(&self.obs),
            f32_bytes(&self.next_obs),
            f32_bytes(&self.actions),
            f32_bytes(&self.rewards),
            self.terminated.clone(),
        ];
        let refs: Vec<&[u8]> = sections.iter().map(Vec::as_slice).collect();
        container::write(path, &refs)?;
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Ok(crc32fast::hash(&bytes))
    }

    /// Reads the buffer saved at `path`, checked against the checksum the checkpoint
    /// recorded and the experiment's widths and capacity.
    pub fn load(
        path: &Path,
        crc: u32,
        capacity: usize,
        obs_dim: usize,
        act_dim: usize,
    ) -> Result<Self> {
        let fail = |m: String| Error::Checkpoint {
            path: path.to_path_buf(),
            message: m,
        };
        let bytes = std::fs::read(path).map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                fail(
                    "the replay buffer this checkpoint names is missing (a resume continues \
                     with its buffer; shipped runs ship without it)"
                        .into(),
                )
            } else {
                Error::io(path, e)
            }
        })?;
        if crc32fast::hash(&bytes) != crc {
            return Err(fail(
                "the replay buffer is not the one the checkpoint was written with".into(),
            ));
        }
        let names: Vec<&str> = REPLAY_SECTIONS.iter().map(|(n, _)| *n).collect();
        let (s, _) = container::read(&bytes, &names, true).map_err(fail)?;
        let h: ReplayHeader =
            serde_json::from_slice(s[0]).map_err(|e| fail(format!("corrupt header: {e}")))?;
        if h.format_version != REPLAY_FORMAT {
            return Err(fail(format!(
                "replay format {} (this build reads {REPLAY_FORMAT})",
                h.format_version
            )));
        }
        if (h.obs_dim, h.act_dim) != (obs_dim, act_dim) {
            return Err(fail(format!(
                "transitions of obs {} → act {}, the experiment's are {obs_dim} → {act_dim}",
                h.obs_dim, h.act_dim
            )));
        }
        if h.capacity != capacity {
            return Err(fail(format!(
                "a buffer of {} transitions, the experiment's sac.buffer_size is {capacity}",
                h.capacity
            )));
        }
        let b = ReplayBuffer {
            obs_dim,
            act_dim,
            capacity,
            obs: f32s(s[1], "obs").map_err(fail)?,
            next_obs: f32s(s[2], "next_obs").map_err(fail)?,
            actions: f32s(s[3], "actions").map_err(fail)?,
            rewards: f32s(s[4], "rewards").map_err(fail)?,
            terminated: s[5].to_vec(),
            cursor: h.cursor,
        };
        let n = h.rows;
        if b.obs.len() != n * obs_dim
            || b.next_obs.len() != n * obs_dim
            || b.actions.len() != n * act_dim
            || b.rewards.len() != n
            || b.terminated.len() != n
            || n > capacity
            || (n < capacity && h.cursor != 0)
            || h.cursor >= capacity.max(1)
        {
            return Err(fail(format!(
                "sections do not hold {n} transitions at ring position {}",
                h.cursor
            )));
        }
        Ok(b)
    }
}
