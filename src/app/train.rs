//! `workbench run`: train with PPO, evaluate the final policy with the experiment's protocol,
//! and keep everything in one run directory ([`RunDir`] owns its layout).

use std::io::IsTerminal;
use std::sync::Arc;

use crate::agents::Trainer;
use crate::agents::log::{CsvText, LogRow};
use crate::app::eval_log::{self, EvalRow};
use crate::app::interrupt::{install_interrupt_handler, interrupted};
use crate::app::output::{atomic_write, write_json};
use crate::app::recording::Recorder;
use crate::app::run_dir::{RunDir, RunSummary, Status};
use crate::error::{Error, Result};
use crate::experiment::Experiment;
use crate::protocol::{self, Summary};

/// Interval of the progress lines printed when standard error is not a terminal.
const PROGRESS_LINE_EVERY: std::time::Duration = std::time::Duration::from_secs(10);

/// Result of a run.
pub struct RunOutcome {
    /// How it ended.
    pub status: Status,
    /// The protocol's summary of the final policy (completed runs).
    pub eval: Option<Summary>,
}

/// What a run has logged so far: empty for a fresh run, read back (up to the checkpoint)
/// for a resumed one.
#[derive(Debug, Clone, Default)]
pub struct History {
    /// Training-log rows.
    pub log: Vec<LogRow>,
    /// Validation rows.
    pub evals: Vec<EvalRow>,
}

impl History {
    /// The rows of a resumed run that its checkpoint at `global_step` covers (the logs are
    /// written with every checkpoint and at every evaluation, so they may run ahead of the
    /// checkpoint: later rows are trained again).
    pub fn until(mut self, global_step: u64) -> Self {
        self.log.retain(|r| r.step <= global_step);
        self.evals.retain(|r| r.step <= global_step);
        self
    }
}

/// How to run.
#[derive(Debug, Clone, Default)]
pub struct TrainOptions {
    /// No progress bar.
    pub quiet: bool,
    /// Also run the test protocol at every validation point and log its count (for
    /// measuring learning curves; never used to choose a policy).
    pub test_curve: bool,
    /// Also stream `run.rrd` to a viewer while training (`--connect`, `--spawn`).
    pub live: crate::app::recording::live::LiveView,
}

/// Trains (fresh or resumed: `trainer` decides which, `history` holds what was logged so
/// far), evaluating on the validation protocol every `run.eval_every` steps and keeping the
/// best policy, then scores the final and the best policy on the test protocol, writing every
/// file of `dir`.
/// An I/O failure on the way (a full disk, a vanished folder) still leaves a
/// `run_summary.json` saying so where the disk allows.
pub fn execute(
    exp: Arc<Experiment>,
    mut trainer: Box<dyn Trainer>,
    history: History,
    dir: &RunDir,
    opts: TrainOptions,
) -> Result<RunOutcome> {
    let out = train_and_evaluate(exp.clone(), trainer.as_mut(), history, dir, opts);
    if let Err(e @ Error::Io { .. }) = &out {
        let failed = summary_of(
            &exp,
            trainer.as_ref(),
            None,
            Status::Failed,
            Some(e.to_string()),
            None,
        );
        // The unfinished recording goes first (a full disk needs the room; `--resume`
        // rewrites it anyway); then the summary, best effort: the disk may refuse it too.
        let _ = std::fs::remove_file(crate::app::output::temp_path(&dir.run_recording()));
        if let Err(w) = write_json(&dir.run_summary(), &failed) {
            eprintln!("warning: could not write the failure summary either: {w}");
        }
    }
    out
}

fn train_and_evaluate(
    exp: Arc<Experiment>,
    trainer: &mut dyn Trainer,
    history: History,
    dir: &RunDir,
    opts: TrainOptions,
) -> Result<RunOutcome> {
    install_interrupt_handler();
    let ckpt = dir.checkpoint();
    let History { mut log, mut evals } = history;
    // `train_log.csv` is written with every checkpoint (before it, so that the log always
    // covers the checkpoint), at every validation point and at the end.
    let mut log_csv = CsvText::new(trainer.metrics(), &log);
    let write_log = |text: &CsvText| atomic_write(&dir.log(), text.as_str().as_bytes());
    let mut best = eval_log::best(&evals).copied();
    let mut eval_time = std::time::Duration::ZERO;
    let mut last_save = std::time::Instant::now();
    // One recording per run; a resumed run rewrites it with the rows logged so far.
    let mut recorder = Recorder::create(&dir.run_recording(), &exp, true, &opts.live)?;
    for row in &log {
        recorder.log_training_row(row)?;
    }
    for row in &evals {
        recorder.log_eval_row(row)?;
    }
    let quiet = opts.quiet;
    let total = trainer.total_timesteps();
    let mut lines = (!quiet && !std::io::stderr().is_terminal()).then(std::time::Instant::now);
    let bar = crate::app::progress::steps_bar(total, trainer.global_step(), quiet, true);
    let summary = |trainer: &dyn Trainer,
                   log: &[LogRow],
                   status: Status,
                   error: Option<String>,
                   eval: Option<&Summary>| {
        summary_of(&exp, trainer, log.last().cloned(), status, error, eval)
    };
    while !trainer.done() {
        let row = match trainer.iterate() {
            Ok(r) => r,
            Err(e) => {
                bar.abandon();
                recorder.finish()?;
                let e = match dir.checkpoint().is_file() {
                    true => Error::Runtime(format!(
                        "{e}; {} holds the state of step {} or earlier (`--resume` continues from it)",
                        dir.checkpoint().display(),
                        trainer.global_step()
                    )),
                    false => Error::Runtime(format!("{e}; no checkpoint had been written yet")),
                };
                write_log(&log_csv)?;
                write_json(
                    &dir.run_summary(),
                    &summary(trainer, &log, Status::Failed, Some(e.to_string()), None),
                )?;
                return Err(e);
            }
        };
        let before = log.last().map_or(0, |r| r.step);
        log_csv.push(&row);
        recorder.log_training_row(&row)?;
        log.push(row.clone());
        let keep = exp.run.keep_policy_every;
        if keep > 0 && before / keep < row.step / keep {
            trainer.save_policy(&dir.kept_policy(row.step))?;
        }
        let every = exp.run.eval_every;
        if every > 0 && before / every < row.step / every {
            let t0 = std::time::Instant::now();
            let e = validation_point(&exp, trainer, row.step, opts.test_curve);
            eval_time += t0.elapsed();
            evals.push(e);
            write_log(&log_csv)?;
            atomic_write(&dir.eval_log(), eval_log::to_csv(&evals).as_bytes())?;
            recorder.log_eval_row(&e)?;
            if best.is_none_or(|b| e.beats(&b)) {
                best = Some(e);
                // The checkpoint first: it never lags the best policy, so a resume keeps the
                // best row, and `reconcile_best` repairs a kill between the two writes.
                trainer.save(&ckpt)?;
                trainer.save_policy(&dir.best_checkpoint())?;
            }
        }
        bar.set_position(trainer.global_step());
        let status = status_line(&row, evals.last());
        if let Some(t) = &mut lines
            && t.elapsed() >= PROGRESS_LINE_EVERY
        {
            // Not a terminal (a file, a pipe, a cluster log): a plain line now and then.
            eprintln!(
                "step {}/{total}  {status}  {:.0} steps/s",
                row.step, row.core.steps_per_second
            );
            *t = std::time::Instant::now();
        }
        bar.set_message(status);
        if trainer.iteration().is_multiple_of(exp.run.checkpoint_every)
            || last_save.elapsed().as_secs_f64() >= exp.run.checkpoint_every_s
        {
            write_log(&log_csv)?;
            trainer.save(&ckpt)?;
            last_save = std::time::Instant::now();
        }
        if interrupted() {
            write_log(&log_csv)?;
            trainer.save(&ckpt)?;
            bar.abandon_with_message("interrupted: checkpoint written");
            recorder.finish()?;
            write_json(
                &dir.run_summary(),
                &summary(trainer, &log, Status::Interrupted, None, None),
            )?;
            return Ok(RunOutcome {
                status: Status::Interrupted,
                eval: None,
            });
        }
    }
    write_log(&log_csv)?;
    trainer.save(&ckpt)?;
    bar.finish_and_clear();
    let stopped_early = |recorder: Recorder| -> Result<RunOutcome> {
        // Ctrl-C during the final evaluations: training is complete and checkpointed;
        // `--resume` runs them.
        eprintln!("interrupted during the final evaluation: checkpoint written");
        recorder.finish()?;
        write_json(
            &dir.run_summary(),
            &summary(trainer, &log, Status::Interrupted, None, None),
        )?;
        Ok(RunOutcome {
            status: Status::Interrupted,
            eval: None,
        })
    };
    let Some(Final {
        eval,
        episodes,
        best: best_eval,
    }) = final_evaluations(&exp, trainer, dir, best.is_some())?
    else {
        return stopped_early(recorder);
    };
    write_json(&dir.eval_summary(), &eval)?;
    if let Some(s) = &best_eval {
        write_json(&dir.eval_best(), s)?;
    }
    recorder.log_episodes(&exp, &episodes)?;
    recorder.finish()?;
    let mut done = summary(trainer, &log, Status::Completed, None, Some(&eval));
    done.best_step = best.map(|b| b.step);
    done.best_eval_successes = best_eval.as_ref().map(|s| s.successes);
    done.eval_time_s = Some(eval_time.as_secs_f64());
    write_json(&dir.run_summary(), &done)?;
    Ok(RunOutcome {
        status: Status::Completed,
        eval: Some(eval),
    })
}

/// One validation point: the current policy on the validation protocol, and with
/// `test_curve` on the test protocol too (never used to choose a policy).
fn validation_point(
    exp: &Arc<Experiment>,
    trainer: &dyn Trainer,
    step: u64,
    test_curve: bool,
) -> EvalRow {
    let v = protocol::evaluate_validation(exp, trainer.policy().as_mut(), exp.run.eval_episodes);
    let test = test_curve.then(|| {
        let t = std::time::Instant::now();
        let s = protocol::evaluate(exp, trainer.policy().as_mut()).0;
        (s, t.elapsed().as_secs_f64())
    });
    let test = test.as_ref().map(|(s, t)| (s, *t));
    EvalRow::new(step, trainer.wall_time_s(), &v, test)
}

/// The progress bar's message (and the plain progress line's middle).
fn status_line(row: &LogRow, validation: Option<&EvalRow>) -> String {
    format!(
        "return {:.2}  success {:.0} %{}",
        row.core.episode_return_mean,
        100.0 * row.core.success_rate,
        validation
            .map(|e| format!("  validation {} / {}", e.successes, e.episodes))
            .unwrap_or_default()
    )
}

/// What a completed run's final evaluations found.
struct Final {
    /// The final policy on the test protocol.
    eval: Summary,
    /// Its episodes (for the recording).
    episodes: Vec<crate::protocol::Episode>,
    /// The best-validation policy on the test protocol, when the run chose one.
    best: Option<Summary>,
}

/// The final policy on the test protocol (with its episodes), and the best-validation
/// policy (`best.ckpt`, when the run chose one); `None` when Ctrl-C stopped them.
fn final_evaluations(
    exp: &Arc<Experiment>,
    trainer: &dyn Trainer,
    dir: &RunDir,
    chose_best: bool,
) -> Result<Option<Final>> {
    let stop = interrupted;
    let Some((eval, episodes)) = protocol::evaluate_until(exp, trainer.policy().as_mut(), &stop)
    else {
        return Ok(None);
    };
    let best = if chose_best && dir.best_checkpoint().is_file() {
        let (inner, _, _) = crate::agents::load_policy(&dir.best_checkpoint(), &exp.scenario)?;
        let mut p = crate::agents::Named {
            inner,
            name: format!(
                "{} best validation ({})",
                exp.kind().name(),
                dir.path().display()
            ),
        };
        match protocol::evaluate_until(exp, &mut p, &stop) {
            Some((s, _)) => Some(s),
            None => return Ok(None),
        }
    } else {
        None
    };
    Ok(Some(Final {
        eval,
        episodes,
        best,
    }))
}

/// `run_summary.json` of a run at this point: how it ended, its step count and time, its
/// last log row, the test protocol's count when there is one (the best-validation fields are
/// filled in by the completed run).
fn summary_of(
    exp: &Experiment,
    trainer: &dyn Trainer,
    final_log: Option<LogRow>,
    status: Status,
    error: Option<String>,
    eval: Option<&Summary>,
) -> RunSummary {
    RunSummary {
        experiment: exp.name().to_string(),
        seed: trainer.seed(),
        status,
        steps: trainer.global_step(),
        iterations: trainer.iteration(),
        wall_time_s: trainer.wall_time_s(),
        final_log,
        error,
        eval_successes: eval.map(|s| s.successes),
        eval_episodes: eval.map(|s| s.episodes),
        best_step: None,
        best_eval_successes: None,
        eval_time_s: None,
    }
}

/// Writes the resolved configuration (the first file of a run directory).
pub fn write_config(dir: &RunDir, exp: &Experiment) -> Result<()> {
    atomic_write(&dir.config(), exp.to_toml().as_bytes())
}

/// Makes `best.ckpt` agree with the best row of a resumed run's validation log: the best
/// policy is always checkpointed first, so when `best.ckpt` is missing or holds another step
/// (a kill between the two writes), the checkpoint at the best row's step is that policy.
pub fn reconcile_best(dir: &RunDir, history: &History) -> Result<()> {
    let Some(best) = eval_log::best(&history.evals) else {
        return Ok(());
    };
    let step_of = |p: &std::path::Path| -> Option<u64> {
        p.is_file()
            .then(|| crate::agents::checkpoint::peek(p).ok())
            .flatten()
            .map(|h| h.global_step)
    };
    if step_of(&dir.best_checkpoint()) != Some(best.step)
        && step_of(&dir.checkpoint()) == Some(best.step)
    {
        let bytes = std::fs::read(dir.checkpoint()).map_err(|e| Error::io(dir.checkpoint(), e))?;
        atomic_write(&dir.best_checkpoint(), &bytes)?;
    }
    Ok(())
}
