//! `workbench run`: train with PPO, evaluate the final policy with the experiment's protocol,
//! and keep everything in one run directory:
//!
//! | file | written |
//! | --- | --- |
//! | `config.toml` | first: the resolved experiment (file + `--set` + `--steps`) |
//! | `train_log.csv` | after every iteration (atomically), columns = `ppo::log::METRICS` |
//! | `checkpoint.ckpt` | every `ppo.checkpoint_every` iterations and at the end |
//! | `run.rrd` | rerun recording: training metrics live, then every evaluation episode |
//! | `eval_summary.json` | after training: the protocol's summary of the final policy |
//! | `run_summary.json` | at the end, also after an interruption or a failure |

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::SystemTime;

use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::evaluation::{self, Summary};
use crate::experiment::Experiment;
use crate::output::{self, atomic_write, write_json};
use crate::ppo::Trainer;
use crate::ppo::log::{LogRow, to_csv};
use crate::ppo::policy::CHECKPOINT_FILE;
use crate::recording::{RUN_RECORDING, Recorder};

pub const CONFIG_FILE: &str = "config.toml";
pub const LOG_FILE: &str = "train_log.csv";
pub const EVAL_FILE: &str = "eval_summary.json";
pub const SUMMARY_FILE: &str = "run_summary.json";

/// Set by the Ctrl-C handler; the trainer stops after the current iteration.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Installs the Ctrl-C handler (once per process).
pub fn install_interrupt_handler() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // Failing to install it (e.g. another handler exists) only loses graceful Ctrl-C.
        if let Err(e) = ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::SeqCst)) {
            eprintln!("warning: Ctrl-C handler not installed: {e}");
        }
    });
}

/// How a run ended.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    Completed,
    Interrupted,
    Failed,
}

/// `run_summary.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunSummary {
    pub experiment: String,
    pub seed: u64,
    pub status: Status,
    pub steps: u64,
    pub iterations: usize,
    pub wall_time_s: f64,
    pub final_log: Option<LogRow>,
    pub error: Option<String>,
    /// Successes of the final policy on the protocol (completed runs).
    pub eval_successes: Option<usize>,
    pub eval_episodes: Option<usize>,
}

/// What `workbench run` was asked to do.
pub struct RunOptions {
    pub seed: u64,
    pub out: Option<PathBuf>,
}

/// Result of a run.
pub struct RunOutcome {
    pub dir: PathBuf,
    pub status: Status,
    pub eval: Option<Summary>,
}

fn timestamp() -> String {
    humantime::format_rfc3339_seconds(SystemTime::now())
        .to_string()
        .replace([':', '-'], "")
        .replace('T', "-")
        .trim_end_matches('Z')
        .to_string()
}

/// Chooses and creates the run directory; refuses to reuse a non-empty one.
pub fn new_run_dir(exp: &Experiment, opts: &RunOptions) -> Result<PathBuf> {
    let dir = match &opts.out {
        Some(d) => {
            if d.exists()
                && std::fs::read_dir(d)
                    .map_err(|e| Error::io(d, e))?
                    .next()
                    .is_some()
            {
                return Err(Error::Usage(format!(
                    "{} already exists and is not empty: runs are never overwritten (use --resume {} to continue it)",
                    d.display(),
                    d.display()
                )));
            }
            d.clone()
        }
        None => output::fresh_dir(&Path::new("recordings").join(&exp.name).join(format!(
            "seed{}-{}",
            opts.seed,
            timestamp()
        ))),
    };
    output::prepare_dir(&dir)?;
    Ok(dir)
}

/// Loads the experiment stored in a run directory (for `--resume` and `eval`).
pub fn stored_experiment(dir: &Path) -> Result<Experiment> {
    let path = dir.join(CONFIG_FILE);
    if !path.is_file() {
        return Err(Error::Usage(format!(
            "{} is not a run directory (no {CONFIG_FILE})",
            dir.display()
        )));
    }
    crate::experiment::load(path.to_str().unwrap_or_default(), Path::new("."), &[])
}

/// Trains (fresh or resumed), then evaluates; `trainer` decides which.
pub fn execute(
    exp: Arc<Experiment>,
    mut trainer: Trainer,
    dir: &Path,
    quiet: bool,
) -> Result<RunOutcome> {
    install_interrupt_handler();
    let ckpt = dir.join(CHECKPOINT_FILE);
    // One recording per run; a resumed run rewrites it with the rows logged so far.
    let mut recorder = Recorder::create(&dir.join(RUN_RECORDING), &exp, true)?;
    for row in trainer.log() {
        recorder.log_training_row(row)?;
    }
    let total = trainer.config().total_timesteps;
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(total);
        b.set_style(
            ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {human_pos}/{human_len} steps  {per_sec}  ETA {eta}  {msg}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        b.set_position(trainer.global_step());
        b
    };
    let summary = |trainer: &Trainer,
                   status: Status,
                   error: Option<String>,
                   eval: Option<&Summary>| RunSummary {
        experiment: exp.name.clone(),
        seed: trainer.seed(),
        status,
        steps: trainer.global_step(),
        iterations: trainer.iteration(),
        wall_time_s: trainer.wall_time_s(),
        final_log: trainer.log().last().copied(),
        error,
        eval_successes: eval.map(|s| s.successes),
        eval_episodes: eval.map(|s| s.episodes),
    };
    while !trainer.done() {
        let row = match trainer.iterate() {
            Ok(r) => r,
            Err(e) => {
                bar.abandon();
                recorder.finish()?;
                write_json(
                    &dir.join(SUMMARY_FILE),
                    &summary(&trainer, Status::Failed, Some(e.to_string()), None),
                )?;
                return Err(e);
            }
        };
        atomic_write(&dir.join(LOG_FILE), to_csv(trainer.log()).as_bytes())?;
        recorder.log_training_row(&row)?;
        bar.set_position(trainer.global_step());
        bar.set_message(format!(
            "return {:.2}  success {:.0} %",
            row.episode_return_mean,
            100.0 * row.success_rate
        ));
        if trainer.iteration() % trainer.config().checkpoint_every == 0 {
            trainer.save(&ckpt)?;
        }
        if INTERRUPTED.load(Ordering::SeqCst) {
            trainer.save(&ckpt)?;
            bar.abandon_with_message("interrupted: checkpoint written");
            recorder.finish()?;
            write_json(
                &dir.join(SUMMARY_FILE),
                &summary(&trainer, Status::Interrupted, None, None),
            )?;
            return Ok(RunOutcome {
                dir: dir.to_path_buf(),
                status: Status::Interrupted,
                eval: None,
            });
        }
    }
    trainer.save(&ckpt)?;
    bar.finish_and_clear();
    let mut policy = trainer.policy();
    let (eval, episodes) = evaluation::evaluate(&exp, &mut policy);
    write_json(&dir.join(EVAL_FILE), &eval)?;
    recorder.log_episodes(&exp, &episodes)?;
    recorder.finish()?;
    write_json(
        &dir.join(SUMMARY_FILE),
        &summary(&trainer, Status::Completed, None, Some(&eval)),
    )?;
    Ok(RunOutcome {
        dir: dir.to_path_buf(),
        status: Status::Completed,
        eval: Some(eval),
    })
}

/// Writes the resolved configuration (the first file of a run directory).
pub fn write_config(dir: &Path, exp: &Experiment) -> Result<()> {
    atomic_write(&dir.join(CONFIG_FILE), exp.to_toml().as_bytes())
}
