//! Output folders and atomic file writes (temp file + rename), so that a crash or Ctrl-C
//! never leaves a half-written summary or checkpoint behind; the advisory lock that keeps
//! a second process from writing into a folder in use.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, flushed and
/// synced, then renamed over `path`.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = temp_path(path);
    let write = || -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    };
    write().map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

/// The temporary name `path` is written under before it is renamed into place:
/// `.<name>.tmp-<pid>` in the same folder ([`is_temp_file`]).
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Serialises `value` as pretty JSON and writes it atomically.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| Error::Runtime(format!("serialising {}: {e}", path.display())))?;
    atomic_write(path, text.as_bytes())
}

/// Creates `dir` (and parents) and checks that a file can be written in it — before any
/// long work starts.
pub fn prepare_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    // A temp file by name, so a folder holding only probes still counts as empty, and the
    // process holding the folder's lock may already have removed it.
    let probe = temp_path(&dir.join("write-test"));
    std::fs::write(&probe, b"").map_err(|e| Error::io(dir, e))?;
    match std::fs::remove_file(&probe) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::io(&probe, e)),
        _ => Ok(()),
    }
}

/// `base`, or `base-2`, `base-3`, … — the first that does not exist yet.
pub fn fresh_dir(base: &Path) -> PathBuf {
    if !base.exists() {
        return base.to_path_buf();
    }
    let name = base
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    (2..)
        .map(|k| base.with_file_name(format!("{name}-{k}")))
        .find(|p| !p.exists())
        .expect("some suffix is free")
}

/// Name of the lock file in a locked folder (it stays when the folder is released).
pub const LOCK_FILE: &str = ".workbench.lock";

/// An exclusive advisory lock on an output folder (`flock` on [`LOCK_FILE`]), held until
/// dropped — also released by the kernel when the process dies, even by SIGKILL. A second
/// `workbench` writing into the folder gets an error naming the holder.
#[derive(Debug)]
pub struct FolderLock {
    _file: std::fs::File,
}

impl FolderLock {
    /// Locks `dir` (which must exist) or fails naming the process that holds it. Once held,
    /// temporary files a killed writer left behind are removed.
    pub fn acquire(dir: &Path) -> Result<FolderLock> {
        let path = dir.join(LOCK_FILE);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let holder = std::fs::read_to_string(&path).unwrap_or_default();
                let holder = holder.trim();
                return Err(Error::Usage(format!(
                    "{} is in use by another workbench process ({}): wait for it to finish, \
                     or choose another folder",
                    dir.display(),
                    if holder.is_empty() {
                        "unknown holder"
                    } else {
                        holder
                    }
                )));
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(Error::io(&path, e)),
        }
        let me = format!(
            "pid {}, `{}`, since {}",
            std::process::id(),
            std::env::args().collect::<Vec<_>>().join(" "),
            humantime::format_rfc3339_seconds(std::time::SystemTime::now())
        );
        use std::io::Seek;
        file.set_len(0).map_err(|e| Error::io(&path, e))?;
        file.seek(std::io::SeekFrom::Start(0))
            .map_err(|e| Error::io(&path, e))?;
        file.write_all(me.as_bytes())
            .map_err(|e| Error::io(&path, e))?;
        remove_stale_temp_files(dir);
        Ok(FolderLock { _file: file })
    }
}

/// Whether `name` is one of [`atomic_write`]'s temporary files (`.<name>.tmp-<pid>`).
pub fn is_temp_file(name: &str) -> bool {
    name.starts_with('.')
        && name
            .rsplit_once(".tmp-")
            .is_some_and(|(_, pid)| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
}

/// Removes temporary files of [`atomic_write`] left in `dir` by a process that was killed
/// mid-write (only called while holding the folder's lock, so no writer is using them).
fn remove_stale_temp_files(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        if is_temp_file(&e.file_name().to_string_lossy()) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Whether `dir` holds nothing but its lock file and temporary files (or does not exist):
/// another process's write probe or a killed writer's leftovers do not make it a run.
pub fn is_empty_dir(dir: &Path) -> Result<bool> {
    if !dir.exists() {
        return Ok(true);
    }
    Ok(std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .flatten()
        .all(|e| {
            let name = e.file_name();
            name == LOCK_FILE || is_temp_file(&name.to_string_lossy())
        }))
}
