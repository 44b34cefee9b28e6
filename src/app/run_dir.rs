//! Run directories: the one owner of their layout. A run directory holds one training run
//! and its evaluation; an evaluation folder (`workbench eval`) holds the evaluation files
//! only. Everything that reads or writes these files asks [`RunDir`] for the paths.
//!
//! The files and when each is written: [`RunDir::LAYOUT`] (also the generated reference's
//! run-directory page).
//!
//! Shipped reference runs are ordinary run directories (without their `.rrd`) under
//! [`SHIPPED_ROOT`]`/<experiment>/seed<k>/`; the seed folder that holds a checkpoint is the
//! experiment's shipped policy.

use std::path::{Path, PathBuf};
use std::time::SystemTime;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::agents::AlgorithmKind;
use crate::agents::log::{LogRow, from_csv};
use crate::app::eval_log::{self, EvalRow};
use crate::app::output;
use crate::error::{Error, Result};
use crate::experiment::{self, Experiment};
use crate::protocol::Summary;

/// Default root of everything the commands write (`recordings/<experiment>/…`), relative to
/// the working directory.
pub const OUTPUT_ROOT: &str = "recordings";

/// Folder of the shipped reference runs, relative to the repository root.
pub const SHIPPED_ROOT: &str = "experiments/trained";

/// How a run ended (`run_summary.json`).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Trained to its step budget and evaluated.
    Completed,
    /// Stopped by Ctrl-C; resumable.
    Interrupted,
    /// Stopped by an error (e.g. a non-finite loss).
    Failed,
}

/// `run_summary.json`.
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
pub struct RunSummary {
    /// Experiment name.
    pub experiment: String,
    /// Training seed.
    pub seed: u64,
    /// How the run ended.
    pub status: Status,
    /// Environment steps trained.
    pub steps: u64,
    /// PPO iterations trained.
    pub iterations: usize,
    /// Seconds of training, all sessions together.
    pub wall_time_s: f64,
    /// The last training-log row: `step` and every column of `train_log.csv` by name
    /// (`null` for a value JSON cannot hold).
    #[schemars(with = "Option<std::collections::BTreeMap<String, Option<f64>>>")]
    pub final_log: Option<LogRow>,
    /// What stopped a failed run.
    pub error: Option<String>,
    /// Successes of the final policy on the protocol (completed runs).
    pub eval_successes: Option<usize>,
    /// Episodes of the protocol (completed runs).
    pub eval_episodes: Option<usize>,
    /// Step of the policy kept as `best.ckpt` (chosen on validation only).
    #[serde(default)]
    pub best_step: Option<u64>,
    /// Test-protocol successes of `best.ckpt` (completed runs).
    #[serde(default)]
    pub best_eval_successes: Option<usize>,
    /// Seconds spent in validation (and `--test-curve`) evaluations during training.
    #[serde(default)]
    pub eval_time_s: Option<f64>,
}

/// One file of the run-directory layout.
pub struct FileSpec {
    /// Its name.
    pub name: &'static str,
    /// When it is written, and what it holds.
    pub written: &'static str,
    /// Its format.
    pub format: Format,
}

/// The format of a run-directory file, as the reference documents it.
pub enum Format {
    /// An experiment file (the field reference).
    Experiment,
    /// The training log (the metrics reference).
    TrainLog,
    /// A checkpoint container (the checkpoint reference).
    Checkpoint,
    /// CSV with one column per property of the schema.
    Csv(fn() -> schemars::Schema),
    /// JSON of this schema.
    Json(fn() -> schemars::Schema),
    /// A rerun recording.
    Recording,
}

/// A run directory (or an evaluation folder) and the paths of its files.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct RunDir {
    path: PathBuf,
}

fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| Error::io(path, e))
}

fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    serde_json::from_str(&read_text(path)?).map_err(|e| Error::Parse {
        origin: path.display().to_string(),
        message: e.to_string(),
    })
}

fn timestamp() -> String {
    humantime::format_rfc3339_seconds(SystemTime::now())
        .to_string()
        .replace([':', '-'], "")
        .replace('T', "-")
        .trim_end_matches('Z')
        .to_string()
}

impl RunDir {
    /// The resolved experiment, written first.
    pub const CONFIG: &'static str = "config.toml";
    /// The training log.
    pub const LOG: &'static str = "train_log.csv";
    /// The trainer's checkpoint (also the trained policy).
    pub const CHECKPOINT: &'static str = "checkpoint.ckpt";
    /// The protocol's summary.
    pub const EVAL: &'static str = "eval_summary.json";
    /// How the run ended.
    pub const SUMMARY: &'static str = "run_summary.json";
    /// A run's recording.
    pub const RUN_RECORDING: &'static str = "run.rrd";
    /// An evaluation folder's recording.
    pub const EVAL_RECORDING: &'static str = "eval.rrd";
    /// The validation log.
    pub const EVAL_LOG: &'static str = "eval_log.csv";
    /// The best validation policy.
    pub const BEST_CHECKPOINT: &'static str = "best.ckpt";
    /// A policy kept along the way (`run.keep_policy_every`): `policy_<step>.ckpt`, the
    /// step zero-padded to 12 digits so that the names sort by step.
    pub const KEPT_POLICY: &'static str = "policy_<step>.ckpt";
    /// The test protocol's summary of the best validation policy.
    pub const EVAL_BEST: &'static str = "eval_best_summary.json";
    /// Repeated draws of the test protocol (`workbench eval --draws`).
    pub const EVAL_DRAWS: &'static str = "eval_draws.json";

    /// The directory at `path` (nothing is checked or created).
    pub fn at(path: impl Into<PathBuf>) -> Self {
        RunDir { path: path.into() }
    }

    /// Chooses and creates a new run directory: `out`, which must be new or empty, or
    /// `recordings/<experiment>/seed<S>-<time>` (suffixed `-2`, `-3`, … when taken).
    pub fn create(
        exp: &Experiment,
        seed: u64,
        out: Option<&Path>,
    ) -> Result<(Self, output::FolderLock)> {
        let refuse = |d: &Path| {
            Error::Usage(format!(
                "{} already exists and is not empty: runs are never overwritten (use --resume {} to continue it)",
                d.display(),
                d.display()
            ))
        };
        let path = match out {
            Some(d) => {
                if !output::is_empty_dir(d)? {
                    return Err(refuse(d));
                }
                d.to_path_buf()
            }
            None => output::fresh_dir(
                &Path::new(OUTPUT_ROOT)
                    .join(&exp.scenario.name)
                    .join(format!("seed{seed}-{}", timestamp())),
            ),
        };
        output::prepare_dir(&path)?;
        let lock = output::FolderLock::acquire(&path)?;
        // Another process may have filled it between the check and the lock.
        if !output::is_empty_dir(&path)? {
            return Err(refuse(&path));
        }
        Ok((RunDir { path }, lock))
    }

    /// Locks an existing run directory for writing (`--resume`).
    pub fn lock(&self) -> Result<output::FolderLock> {
        output::FolderLock::acquire(&self.path)
    }

    /// Creates and locks an evaluation folder: `out`, or
    /// `recordings/<experiment>/eval-<label>` (suffixed when taken).
    pub fn create_eval(
        experiment: &str,
        label: &str,
        out: Option<&Path>,
    ) -> Result<(Self, output::FolderLock)> {
        let path = match out {
            Some(d) => d.to_path_buf(),
            None => output::fresh_dir(
                &Path::new(OUTPUT_ROOT)
                    .join(experiment)
                    .join(format!("eval-{label}")),
            ),
        };
        output::prepare_dir(&path)?;
        let lock = output::FolderLock::acquire(&path)?;
        Ok((RunDir { path }, lock))
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.path
    }
    /// Path of a file of the layout (one of the constants above).
    pub fn file(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }
    /// `config.toml`.
    pub fn config(&self) -> PathBuf {
        self.file(Self::CONFIG)
    }
    /// `train_log.csv`.
    pub fn log(&self) -> PathBuf {
        self.file(Self::LOG)
    }
    /// `checkpoint.ckpt`.
    pub fn checkpoint(&self) -> PathBuf {
        self.file(Self::CHECKPOINT)
    }
    /// `eval_summary.json`.
    pub fn eval_summary(&self) -> PathBuf {
        self.file(Self::EVAL)
    }
    /// `run_summary.json`.
    pub fn run_summary(&self) -> PathBuf {
        self.file(Self::SUMMARY)
    }
    /// `run.rrd`.
    pub fn run_recording(&self) -> PathBuf {
        self.file(Self::RUN_RECORDING)
    }
    /// `eval.rrd`.
    pub fn eval_recording(&self) -> PathBuf {
        self.file(Self::EVAL_RECORDING)
    }

    /// `eval_log.csv`.
    pub fn eval_log(&self) -> PathBuf {
        self.file(Self::EVAL_LOG)
    }
    /// `best.ckpt`.
    pub fn best_checkpoint(&self) -> PathBuf {
        self.file(Self::BEST_CHECKPOINT)
    }
    /// `policy_<step>.ckpt`: the policy kept at `step` ([`RunDir::KEPT_POLICY`]).
    pub fn kept_policy(&self, step: u64) -> PathBuf {
        self.file(&format!("policy_{step:012}.ckpt"))
    }
    /// Whether `name` is a kept policy's file name ([`RunDir::kept_policy`]: 12 digits, or
    /// more for a step past 10¹² − 1, which `run.total_timesteps`' limit allows).
    pub fn is_kept_policy(name: &str) -> bool {
        name.strip_prefix("policy_")
            .and_then(|r| r.strip_suffix(".ckpt"))
            .is_some_and(|d| d.len() >= 12 && d.bytes().all(|b| b.is_ascii_digit()))
    }
    /// Whether `name` is one of the layout's files (a kept policy's pattern included).
    fn in_layout(name: &str) -> bool {
        Self::LAYOUT.iter().any(|f| f.name == name) || Self::is_kept_policy(name)
    }
    /// `eval_best_summary.json`.
    pub fn eval_best(&self) -> PathBuf {
        self.file(Self::EVAL_BEST)
    }
    /// `eval_draws.json`.
    pub fn eval_draws(&self) -> PathBuf {
        self.file(Self::EVAL_DRAWS)
    }

    /// The validation log (empty when the run has none yet).
    pub fn read_eval_log(&self) -> Result<Vec<EvalRow>> {
        let path = self.eval_log();
        if !path.exists() {
            return Ok(Vec::new());
        }
        eval_log::from_csv(&read_text(&path)?).map_err(|message| Error::Parse {
            origin: path.display().to_string(),
            message,
        })
    }

    /// Whether `path` holds a run (a configuration and a training log).
    pub fn is_run(path: &Path) -> bool {
        path.join(Self::CONFIG).is_file() && path.join(Self::LOG).is_file()
    }

    /// Whether the run completed: its summary says so and its evaluation is there.
    pub fn is_completed(&self) -> bool {
        self.read_summary()
            .is_ok_and(|s| s.status == Status::Completed)
            && self.eval_summary().is_file()
    }

    /// Every file a run directory or an evaluation folder may hold, when it is written and
    /// what format it has: the one list of the layout (the reference's run-directory page is
    /// generated from it).
    pub const LAYOUT: &'static [FileSpec] = &[
        FileSpec {
            name: Self::CONFIG,
            written: "first: the resolved experiment (the file, `--set`, `--steps`); a resumed run reads it back",
            format: Format::Experiment,
        },
        FileSpec {
            name: Self::LOG,
            written: "with every checkpoint and validation point (rewritten atomically): one row per iteration",
            format: Format::TrainLog,
        },
        FileSpec {
            name: Self::CHECKPOINT,
            written: "every `run.checkpoint_every` iterations, every `run.checkpoint_every_s` seconds and at the end: the trainer's whole state (also the trained policy)",
            format: Format::Checkpoint,
        },
        FileSpec {
            name: Self::EVAL_LOG,
            written: "after every validation evaluation during training (every `run.eval_every` steps)",
            format: Format::Csv(|| schemars::schema_for!(crate::app::eval_log::EvalRow)),
        },
        FileSpec {
            name: Self::BEST_CHECKPOINT,
            written: "whenever a validation evaluation beats the best so far (successes, then 5th-percentile separation)",
            format: Format::Checkpoint,
        },
        FileSpec {
            name: Self::KEPT_POLICY,
            written: "every `run.keep_policy_every` environment steps (none by default): the policy of that step, its step zero-padded to 12 digits (`policy_000001000000.ckpt`)",
            format: Format::Checkpoint,
        },
        FileSpec {
            name: Self::EVAL,
            written: "after training (or by `workbench eval`): the test protocol's summary of the final policy",
            format: Format::Json(|| schemars::schema_for!(crate::protocol::Summary)),
        },
        FileSpec {
            name: Self::EVAL_BEST,
            written: "after training: the test protocol's summary of `best.ckpt` (the same schema as `eval_summary.json`)",
            format: Format::Json(|| schemars::schema_for!(crate::protocol::Summary)),
        },
        FileSpec {
            name: Self::SUMMARY,
            written: "at the end of a run, also after an interruption or a failure",
            format: Format::Json(|| schemars::schema_for!(RunSummary)),
        },
        FileSpec {
            name: Self::RUN_RECORDING,
            written: "at the end of a run (under a temporary name until complete): training metrics, then every test episode",
            format: Format::Recording,
        },
        FileSpec {
            name: Self::EVAL_RECORDING,
            written: "by `workbench eval` (under a temporary name until complete): every test episode",
            format: Format::Recording,
        },
        FileSpec {
            name: Self::EVAL_DRAWS,
            written: "by `workbench eval --draws N`: the test protocol drawn N times",
            format: Format::Json(|| schemars::schema_for!(crate::protocol::draws::Draws)),
        },
    ];

    /// Removes what a run that never wrote a checkpoint left behind, so that it can start
    /// again in the same folder (`run --continue`). Only the layout's own files go; a
    /// folder holding anything else is refused, and so is one another process is using.
    pub fn clear_unstarted(&self) -> Result<()> {
        if !self.path.exists() {
            return Ok(());
        }
        let _lock = output::FolderLock::acquire(&self.path)?;
        if self.has_checkpoint() {
            return Err(Error::Runtime(format!(
                "{} holds a checkpoint: it is resumed, never cleared",
                self.path.display()
            )));
        }
        let entries: Vec<_> = std::fs::read_dir(&self.path)
            .map_err(|e| Error::io(&self.path, e))?
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        if let Some(other) = entries.iter().find(|n| {
            !Self::in_layout(n) && n.as_str() != output::LOCK_FILE && !output::is_temp_file(n)
        }) {
            return Err(Error::Usage(format!(
                "{} holds `{other}`, which is not a run's file: it is not cleared for a new run",
                self.path.display()
            )));
        }
        for n in entries {
            if Self::in_layout(&n) || output::is_temp_file(&n) {
                let p = self.path.join(&n);
                std::fs::remove_file(&p).map_err(|e| Error::io(&p, e))?;
            }
        }
        Ok(())
    }

    /// Whether a checkpoint is there.
    pub fn has_checkpoint(&self) -> bool {
        self.checkpoint().is_file()
    }

    /// The experiment stored in `config.toml`.
    pub fn read_experiment(&self) -> Result<Experiment> {
        let path = self.config();
        if !path.is_file() {
            return Err(Error::Usage(format!(
                "{} is not a run directory (no {})",
                self.path.display(),
                Self::CONFIG
            )));
        }
        let source = experiment::Source {
            origin: path.display().to_string(),
            text: read_text(&path)?,
        };
        experiment::from_source(&source, &[])
    }

    /// The training log.
    pub fn read_log(&self) -> Result<Vec<LogRow>> {
        let path = self.log();
        from_csv(&read_text(&path)?).map_err(|message| Error::Parse {
            origin: path.display().to_string(),
            message,
        })
    }

    /// The evaluation summary.
    pub fn read_eval(&self) -> Result<Summary> {
        read_json(&self.eval_summary())
    }

    /// The test protocol's summary of `best.ckpt` (`None` when the run has none).
    pub fn read_eval_best(&self) -> Result<Option<Summary>> {
        let path = self.eval_best();
        if !path.is_file() {
            return Ok(None);
        }
        read_json(&path).map(Some)
    }

    /// The run summary.
    pub fn read_summary(&self) -> Result<RunSummary> {
        read_json(&self.run_summary())
    }

    /// Run directories under `roots`: a root may itself be a run directory, or hold them up
    /// to three levels down (`experiments/trained/<experiment>/<algorithm>/seed<k>`). Sorted
    /// within each root.
    pub fn find(roots: &[PathBuf]) -> Result<Vec<RunDir>> {
        let mut runs = Vec::new();
        for root in roots {
            if !root.is_dir() {
                return Err(Error::Usage(format!("{} is not a folder", root.display())));
            }
            if Self::is_run(root) {
                runs.push(RunDir::at(root));
                continue;
            }
            let mut level = vec![root.clone()];
            for _ in 0..3 {
                let mut next = Vec::new();
                for d in &level {
                    let mut entries: Vec<PathBuf> = std::fs::read_dir(d)
                        .map_err(|e| Error::io(d, e))?
                        .flatten()
                        .map(|e| e.path())
                        .filter(|p| p.is_dir())
                        .collect();
                    entries.sort();
                    for p in entries {
                        if Self::is_run(&p) {
                            runs.push(RunDir::at(p));
                        } else {
                            next.push(p);
                        }
                    }
                }
                level = next;
            }
        }
        Ok(runs)
    }
}

/// Where the shipped runs of `experiment` trained by `algorithm` live under `root`: the
/// experiment's folder for PPO (the paper's algorithm and every file's default), its
/// `<algorithm>/` subfolder for another (`experiments/trained/<experiment>/<algorithm>/seed<k>`).
pub fn shipped_folder(root: &Path, experiment: &str, algorithm: AlgorithmKind) -> PathBuf {
    if algorithm == AlgorithmKind::Ppo {
        root.join(experiment)
    } else {
        root.join(experiment).join(algorithm.name())
    }
}

/// The file beside another algorithm's shipped seed folders that says how they were trained.
pub const SHIPPED_OVERRIDES: &str = "overrides.toml";

/// `overrides.toml` of a shipped folder: each seed run is `workbench run <experiment>
/// --seed <k> --test-curve` with these `--set` overrides of the experiment file.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ShippedOverrides {
    /// The `--set` overrides, `key=value` in the command's form.
    pub set: Vec<String>,
}

/// The `--set` overrides the shipped runs of `experiment` by `algorithm` were trained with:
/// none for PPO's paper rows (trained from the file as it is), the folder's
/// [`SHIPPED_OVERRIDES`] for another algorithm (which names the algorithm first).
pub fn shipped_overrides(
    root: &Path,
    experiment: &str,
    algorithm: AlgorithmKind,
) -> Result<Vec<String>> {
    if algorithm == AlgorithmKind::Ppo {
        return Ok(Vec::new());
    }
    let path = shipped_folder(root, experiment, algorithm).join(SHIPPED_OVERRIDES);
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let o: ShippedOverrides = toml::from_str(&text).map_err(|e| Error::Invalid {
        origin: path.display().to_string(),
        field: "set".into(),
        message: e.message().to_string(),
    })?;
    let kind = format!("algorithm.kind=\"{}\"", algorithm.name());
    if o.set.first() != Some(&kind) {
        return Err(Error::Invalid {
            origin: path.display().to_string(),
            field: "set".into(),
            message: format!("must start with {kind}"),
        });
    }
    Ok(o.set)
}

/// The seed run directories shipped for `experiment` under `root` (PPO's), sorted.
pub fn shipped_runs(root: &Path, experiment: &str) -> Vec<RunDir> {
    shipped_runs_of(root, experiment, AlgorithmKind::Ppo)
}

/// The seed run directories of `algorithm` shipped for `experiment` under `root`, sorted.
pub fn shipped_runs_of(root: &Path, experiment: &str, algorithm: AlgorithmKind) -> Vec<RunDir> {
    let dir = shipped_folder(root, experiment, algorithm);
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
    runs.into_iter().map(RunDir::at).collect()
}

/// A policy named as `eval --policy` takes it: a baseline, a run directory or a checkpoint
/// file (checked against `exp`: any experiment of the same layout, with a note when it was
/// trained on another). `name` renames a trained policy (default `<algorithm> (<spec>)`; a
/// baseline keeps its own). Returns it with its label for folder names (the algorithm's or
/// the baseline's name).
pub fn resolve_policy(
    spec: &str,
    exp: &Experiment,
    name: Option<String>,
) -> Result<(Box<dyn crate::agents::Policy>, String)> {
    use crate::agents;
    if let Some(b) = agents::find_baseline(spec) {
        if name.is_some() {
            return Err(Error::Usage(format!(
                "a baseline keeps its name (`{}`)",
                b.name
            )));
        }
        return Ok(((b.make)(&exp.scenario, &exp.baselines), b.name.to_string()));
    }
    let path = Path::new(spec);
    let file = if path.is_dir() {
        RunDir::at(path).checkpoint()
    } else {
        path.to_path_buf()
    };
    if !file.is_file() {
        return Err(Error::Usage(format!(
            "unknown policy `{spec}`: neither a baseline ({}) nor a checkpoint file or run directory",
            agents::baseline_names()
        )));
    }
    let (inner, header, note) = agents::load_policy(&file, &exp.scenario)?;
    if let Some(note) = note {
        eprintln!("note: {spec}: {note}");
    }
    let name = name.unwrap_or_else(|| format!("{} ({spec})", header.algorithm));
    Ok((Box::new(agents::Named { inner, name }), header.algorithm))
}

/// The shipped policy (the seed run holding a checkpoint) of `experiment` under `root`.
pub fn shipped_policy(root: &Path, experiment: &str) -> Option<RunDir> {
    shipped_runs(root, experiment)
        .into_iter()
        .find(RunDir::has_checkpoint)
}
