//! Which evaluation episodes a recording replays step by step (`--record`).

use super::*;

/// Which evaluation episodes a recording holds step by step (`workbench eval --record`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EpisodeSelection {
    /// Every episode (the default).
    All,
    /// The failed ones.
    Failures,
    /// These episode indices.
    Indices(std::collections::BTreeSet<usize>),
}

impl EpisodeSelection {
    /// Parses `failures`, `all` or a list such as `3,17,200-210` against a protocol of
    /// `episodes` episodes (indices from 0).
    pub fn parse(spec: &str, episodes: usize) -> std::result::Result<Self, String> {
        match spec.trim() {
            "all" => return Ok(EpisodeSelection::All),
            "failures" => return Ok(EpisodeSelection::Failures),
            _ => {}
        }
        let index = |t: &str| -> std::result::Result<u64, String> {
            let k: usize = t.trim().parse().map_err(|_| {
                format!("`{t}` is not an episode index (use e.g. 3,17,200-210 or failures)")
            })?;
            if k >= episodes {
                return Err(format!(
                    "episode {k} is beyond the protocol's {episodes} episodes (0–{})",
                    episodes.saturating_sub(1)
                ));
            }
            Ok(k as u64)
        };
        let set = crate::app::ranges::parse(spec, index, episodes as u64)?
            .into_iter()
            .map(|k| k as usize)
            .collect();
        Ok(EpisodeSelection::Indices(set))
    }

    /// Whether `e` is recorded step by step.
    pub fn keeps(&self, e: &Episode) -> bool {
        match self {
            EpisodeSelection::All => true,
            EpisodeSelection::Failures => !e.metrics.success,
            EpisodeSelection::Indices(set) => set.contains(&e.metrics.index),
        }
    }
}
