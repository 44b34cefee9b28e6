#![allow(dead_code)]
//! Helpers shared by the integration tests.

use std::path::Path;
use std::process::{Command, Output};
use std::sync::Arc;

use workbench::experiment::{self, Experiment};

/// The short PPO schedule every quick training test uses: 4 environments × 128 steps
/// (batch 512), 2 minibatches, 2 epochs.
pub const SHORT_SCHEDULE: [&str; 4] = [
    "ppo.num_envs=4",
    "ppo.num_steps=128",
    "ppo.num_minibatches=2",
    "ppo.update_epochs=2",
];

/// Samples per iteration of [`SHORT_SCHEDULE`].
pub const SHORT_BATCH: u64 = 4 * 128;

/// [`SHORT_SCHEDULE`] as `--set` arguments of the binary.
pub fn short_set_args() -> Vec<&'static str> {
    SHORT_SCHEDULE.iter().flat_map(|s| ["--set", *s]).collect()
}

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

/// The error loading a built-in experiment with overrides gives (it must fail), as text.
pub fn load_error(name: &str, set: &[&str]) -> String {
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    match experiment::load(
        name,
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("experiments")
            .as_path(),
        &set,
    ) {
        Ok(_) => panic!("{name} with {set:?} loaded; expected an error"),
        Err(e) => e.to_string(),
    }
}

/// A built-in experiment with [`SHORT_SCHEDULE`] and further overrides.
pub fn short_exp(name: &str, set: &[&str]) -> Arc<Experiment> {
    let mut all: Vec<&str> = SHORT_SCHEDULE.to_vec();
    all.extend_from_slice(set);
    exp(name, &all)
}

/// Runs the built `workbench` binary in the repository root.
pub fn workbench(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_workbench"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("binary runs")
}

/// Standard error of a finished process, as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Trains a short run of `exp` (the [`SHORT_SCHEDULE`]) for `steps` into `out` through the
/// binary, with further arguments; panics with the process's error output on failure.
pub fn short_run(exp: &str, out: &Path, steps: &str, extra: &[&str]) {
    let mut args = vec![
        "-q",
        "run",
        exp,
        "--out",
        out.to_str().unwrap(),
        "--steps",
        steps,
    ];
    args.extend(short_set_args());
    args.extend_from_slice(extra);
    let o = workbench(&args);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// Asserts that `dir` holds every file of a completed run directory.
pub fn assert_complete_run(dir: &Path) {
    use workbench::app::run_dir::RunDir;
    for f in [
        RunDir::CONFIG,
        RunDir::LOG,
        RunDir::CHECKPOINT,
        RunDir::EVAL,
        RunDir::SUMMARY,
        RunDir::RUN_RECORDING,
    ] {
        assert!(dir.join(f).is_file(), "{}: {f} missing", dir.display());
    }
    assert!(RunDir::at(dir).is_completed(), "{}", dir.display());
}
