//! `workbench run`: train with PPO, evaluate the final policy with the experiment's protocol,
//! and keep everything in one run directory ([`RunDir`] owns its layout).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use indicatif::{ProgressBar, ProgressStyle};

use crate::agents::ppo::Trainer;
use crate::agents::ppo::log::{LogRow, to_csv};
use crate::app::output::{atomic_write, write_json};
use crate::app::recording::Recorder;
use crate::app::run_dir::{RunDir, RunSummary, Status};
use crate::error::Result;
use crate::protocol::{self, Summary};
use crate::sim::Experiment;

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

/// Result of a run.
pub struct RunOutcome {
    /// How it ended.
    pub status: Status,
    /// The protocol's summary of the final policy (completed runs).
    pub eval: Option<Summary>,
}

/// Trains (fresh or resumed: `trainer` decides which, `log` holds the rows trained so far),
/// then evaluates, writing every file of `dir`.
pub fn execute(
    exp: Arc<Experiment>,
    mut trainer: Trainer,
    mut log: Vec<LogRow>,
    dir: &RunDir,
    quiet: bool,
) -> Result<RunOutcome> {
    install_interrupt_handler();
    let ckpt = dir.checkpoint();
    // One recording per run; a resumed run rewrites it with the rows logged so far.
    let mut recorder = Recorder::create(&dir.run_recording(), &exp, true)?;
    for row in &log {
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
                   log: &[LogRow],
                   status: Status,
                   error: Option<String>,
                   eval: Option<&Summary>| RunSummary {
        experiment: exp.name.clone(),
        seed: trainer.seed(),
        status,
        steps: trainer.global_step(),
        iterations: trainer.iteration(),
        wall_time_s: trainer.wall_time_s(),
        final_log: log.last().copied(),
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
                    &dir.summary(),
                    &summary(&trainer, &log, Status::Failed, Some(e.to_string()), None),
                )?;
                return Err(e);
            }
        };
        log.push(row);
        atomic_write(&dir.log(), to_csv(&log).as_bytes())?;
        recorder.log_training_row(&row)?;
        bar.set_position(trainer.global_step());
        bar.set_message(format!(
            "return {:.2}  success {:.0} %",
            row.episode_return_mean,
            100.0 * row.success_rate
        ));
        if trainer
            .iteration()
            .is_multiple_of(trainer.config().checkpoint_every)
        {
            trainer.save(&ckpt)?;
        }
        if INTERRUPTED.load(Ordering::SeqCst) {
            trainer.save(&ckpt)?;
            bar.abandon_with_message("interrupted: checkpoint written");
            recorder.finish()?;
            write_json(
                &dir.summary(),
                &summary(&trainer, &log, Status::Interrupted, None, None),
            )?;
            return Ok(RunOutcome {
                status: Status::Interrupted,
                eval: None,
            });
        }
    }
    trainer.save(&ckpt)?;
    bar.finish_and_clear();
    let mut policy = trainer.policy();
    let (eval, episodes) = protocol::evaluate(&exp, &mut policy);
    write_json(&dir.eval(), &eval)?;
    recorder.log_episodes(&exp, &episodes)?;
    recorder.finish()?;
    write_json(
        &dir.summary(),
        &summary(&trainer, &log, Status::Completed, None, Some(&eval)),
    )?;
    Ok(RunOutcome {
        status: Status::Completed,
        eval: Some(eval),
    })
}

/// Writes the resolved configuration (the first file of a run directory).
pub fn write_config(dir: &RunDir, exp: &Experiment) -> Result<()> {
    atomic_write(&dir.config(), exp.to_toml().as_bytes())
}

/// The rows of a resumed run's log that its checkpoint covers (the log is written every
/// iteration, the checkpoint every few: rows after the checkpoint are trained again).
pub fn log_until(mut log: Vec<LogRow>, global_step: u64) -> Vec<LogRow> {
    log.retain(|r| r.step <= global_step);
    log
}
