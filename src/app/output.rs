//! Output folders: creating and probing them, fresh names, the advisory lock that keeps a
//! second process from writing into a folder in use. Atomic writes are [`crate::atomic`]'s.

use std::io::Write;
use std::path::{Path, PathBuf};

pub use crate::atomic::{atomic_write, temp_path, write_json};
use crate::error::{Error, Result};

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
