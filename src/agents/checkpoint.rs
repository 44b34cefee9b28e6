//! The checkpoint container every algorithm writes: `UASWBCK3` magic, length-prefixed
//! (u64 little-endian) sections — the trainer's state as JSON first, then the algorithm's
//! tensor records — and the CRC-32 (little-endian) of everything before it, checked before
//! anything is parsed, so a flipped bit anywhere is reported as corruption. Files of the
//! first formats (magic `UASWBCK1`, no checksum) still read. The state names its algorithm
//! and format version ([`Header`]), so a file is routed to the algorithm that wrote it.

use std::path::Path;

use serde::Deserialize;

use crate::atomic::atomic_write;
use crate::error::{Error, Result};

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
