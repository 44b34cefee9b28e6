#![allow(dead_code)]
use std::path::Path;
use std::process::{Command, Output};
use std::sync::Arc;

use workbench::experiment::{self, Experiment};

/// Loads a built-in experiment (the repo's `experiments/` folder) with overrides.
pub fn exp(name: &str, set: &[&str]) -> Arc<Experiment> {
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    Arc::new(
        experiment::load(
            name,
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("experiments")
                .as_path(),
            &set,
        )
        .expect("experiment loads"),
    )
}

/// Runs the built `workbench` binary in the repository root.
pub fn workbench(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_workbench"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("binary runs")
}
