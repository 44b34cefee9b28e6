//! The shipped reference runs: `experiments/trained/<experiment>/seed<k>/` are ordinary run
//! directories (without their `.rrd`), one per seed; the seed folder that holds
//! `checkpoint.ckpt` is the shipped policy of that experiment.

use std::path::{Path, PathBuf};

use crate::ppo::policy::CHECKPOINT_FILE;

/// Folder of the shipped runs, relative to the repository root.
pub const TRAINED_DIR: &str = "experiments/trained";

/// The seed run directories shipped for `experiment`, sorted.
pub fn shipped_runs(root: &Path, experiment: &str) -> Vec<PathBuf> {
    let dir = root.join(experiment);
    let mut runs: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map(|it| {
            it.flatten()
                .map(|e| e.path())
                .filter(|p| {
                    p.is_dir()
                        && p.file_name()
                            .is_some_and(|n| n.to_string_lossy().starts_with("seed"))
                })
                .collect()
        })
        .unwrap_or_default();
    runs.sort();
    runs
}

/// The shipped policy (run directory holding a checkpoint) of `experiment`, if any.
pub fn shipped_policy(root: &Path, experiment: &str) -> Option<PathBuf> {
    shipped_runs(root, experiment)
        .into_iter()
        .find(|d| d.join(CHECKPOINT_FILE).is_file())
}
