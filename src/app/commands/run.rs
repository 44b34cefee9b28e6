//! `workbench run`: one training run (fresh, resumed or continued), or with `--seeds` a
//! multi-seed study on an executor.

use std::path::Path;
use std::sync::Arc;

use crate::app::cli::*;
use crate::app::jobs::Executor;
use crate::app::run_dir::{self, RunDir, Status};
use crate::app::start::{self, RunStart};
use crate::app::train;
use crate::error::exit;
use crate::error::{Error, Result};
use crate::experiment;

pub(crate) fn cmd_run(cli: &Cli, args: &RunArgs) -> Result<i32> {
    if args.steps == Some(0) {
        return Err(Error::Usage("--steps must be >= 1".into()));
    }
    if let Some(seeds) = &args.seeds {
        return cmd_study(cli, args, seeds);
    }
    if args.executor.executor != Executor::Local
        || args.executor.jobs.is_some()
        || args.executor.dry_run
    {
        return Err(Error::Usage(
            "--executor, --jobs and --dry-run apply to a multi-seed study: pass --seeds LIST"
                .into(),
        ));
    }
    let live = args.viewer.live()?;
    let request = start::Request {
        experiment: &args.exp.experiment,
        experiments_dir: &cli.experiments_dir,
        set: &args.exp.set,
        steps: args.steps,
        seed: args.seed,
        out: args.out.as_deref(),
        resume: args.resume.as_deref(),
        continue_run: args.continue_run,
    };
    let start = start::decide(&request)?;
    let resumed_by_continue = args.continue_run;
    let (exp, trainer, history, dir, _lock) = match start {
        RunStart::Complete(out) => {
            if !cli.quiet {
                println!("{} is complete already: nothing to do", out.display());
            }
            return Ok(exit::OK);
        }
        RunStart::Resume(path) => {
            let path = &path;
            if !args.exp.set.is_empty() && !resumed_by_continue {
                return Err(Error::Usage(
                    "--set cannot change a resumed run: it continues with its stored config.toml"
                        .into(),
                ));
            }
            let dir = RunDir::at(path);
            let stored = dir.read_experiment()?;
            let asked = experiment::locate(&args.exp.experiment, &cli.experiments_dir)
                .ok()
                .and_then(|src| experiment::from_source(&src, &[]).ok())
                .map(|e| e.name().to_string())
                .unwrap_or_else(|| args.exp.experiment.clone());
            if asked != stored.name() {
                return Err(Error::Usage(format!(
                    "{} holds a run of `{}`, not `{asked}`",
                    path.display(),
                    stored.name()
                )));
            }
            let lock = dir.lock()?;
            let src = experiment::Source {
                origin: dir.config().display().to_string(),
                text: stored.to_toml(),
            };
            let exp = Arc::new(experiment::from_source(&src, &request.steps_override())?);
            let trainer = crate::agents::resume_trainer(&exp.train_setup(), &dir.checkpoint())?;
            if resumed_by_continue && trainer.seed() != args.seed {
                return Err(Error::Usage(format!(
                    "{} holds a run of seed {}, not {}: --continue only continues the same run",
                    path.display(),
                    trainer.seed(),
                    args.seed
                )));
            }
            if resumed_by_continue {
                // Also with -q: a task's log says that it resumed.
                eprintln!(
                    "continuing {} from its checkpoint at step {}",
                    path.display(),
                    trainer.global_step()
                );
            }
            let trained = trainer.global_step();
            if let start::Extension::Extend(n) =
                start::extension(path, trained, args.steps, dir.is_completed())?
                && !cli.quiet
            {
                println!(
                    "extending the completed run {} from {trained} to {n} steps \
                     (its summaries will be rewritten at the end)",
                    path.display()
                );
            }
            let history = train::History {
                log: dir.read_log()?,
                evals: dir.read_eval_log()?,
            }
            .until(trainer.global_step());
            train::reconcile_best(&dir, &history)?;
            train::write_config(&dir, &exp)?;
            (exp, trainer, history, dir, lock)
        }
        RunStart::Fresh => {
            let (exp, was) = crate::app::budget::apply(experiment::load(
                &args.exp.experiment,
                &cli.experiments_dir,
                &request.overrides(),
            )?)?;
            if let Some(was) = was {
                eprintln!(
                    "{}={} caps run.total_timesteps at {} (the experiment asks {was})",
                    crate::app::budget::VAR,
                    exp.run.total_timesteps,
                    exp.run.total_timesteps
                );
            }
            let exp = Arc::new(exp);
            // The trainer first: one the machine cannot hold is refused before the folder.
            let trainer = crate::agents::new_trainer(&exp.train_setup(), args.seed)?;
            let (dir, lock) = RunDir::create(&exp, args.seed, args.out.as_deref())?;
            train::write_config(&dir, &exp)?;
            (exp, trainer, train::History::default(), dir, lock)
        }
    };
    if !cli.quiet {
        println!(
            "training {} with {} for {} steps ({}) into {}",
            exp.scenario.name,
            exp.kind().name(),
            exp.run.total_timesteps,
            trainer.profile().schedule,
            dir.path().display()
        );
    }
    let opts = train::TrainOptions {
        quiet: cli.quiet,
        test_curve: args.test_curve,
        live,
    };
    let outcome = train::execute(exp, trainer, history, &dir, opts)?;
    match outcome.status {
        Status::Interrupted => {
            eprintln!(
                "interrupted: checkpoint and summary written to {}",
                dir.path().display()
            );
            Ok(exit::INTERRUPTED)
        }
        _ => {
            if let Some(eval) = &outcome.eval {
                println!("{}", eval.table());
            }
            println!("run written to {}", dir.path().display());
            Ok(exit::OK)
        }
    }
}

/// `run --seeds`: one configuration over seeds, as a study of one variant.
pub(crate) fn cmd_study(cli: &Cli, args: &RunArgs, seeds: &str) -> Result<i32> {
    use crate::app::study::{ComparePlan, Variant};
    let seeds =
        crate::app::jobs::parse_seeds(seeds).map_err(|m| Error::Usage(format!("--seeds {m}")))?;
    if args.viewer.connect.is_some() || args.viewer.spawn || args.test_curve {
        return Err(Error::Usage(
            "--connect, --spawn and --test-curve apply to a single run, not to --seeds".into(),
        ));
    }
    let exp = load(&cli.experiments_dir, &args.exp)?;
    let name: String = exp
        .scenario
        .name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let out = args.out.clone().unwrap_or_else(|| {
        Path::new(run_dir::OUTPUT_ROOT)
            .join(&exp.scenario.name)
            .join(format!("seeds{}", crate::app::jobs::seed_list(&seeds)))
    });
    let plan = ComparePlan {
        experiment: args.exp.experiment.clone(),
        experiments_dir: cli.experiments_dir.clone(),
        base_set: args.exp.set.clone(),
        variants: vec![Variant {
            name,
            set: Vec::new(),
        }],
        seeds,
        steps: args.steps,
        out,
        quiet: cli.quiet,
        flat: true,
    };
    let label = format!("{}-seeds", exp.scenario.name);
    run_study(cli, &plan, &args.executor, &label)
}

/// Runs a study's plan on its executor (or prints its dry run), then prints its table.
pub(crate) fn run_study(
    cli: &Cli,
    plan: &crate::app::study::ComparePlan,
    executor: &ExecutorArgs,
    label: &str,
) -> Result<i32> {
    use crate::app::study;
    let (runner, threads) = executor.runner(cli.quiet, label, &plan.out)?;
    if executor.dry_run {
        print!("{}", study::dry_run(plan, runner.as_ref(), threads)?);
        return Ok(exit::OK);
    }
    let outcome = study::compare(plan, runner.as_ref(), threads)?;
    if let Some(pending) = &outcome.pending {
        println!("{pending}");
        return Ok(exit::OK);
    }
    println!("{}", outcome.markdown);
    println!(
        "{} runs trained, {} already complete (skipped); outputs in {}",
        outcome.trained,
        outcome.results.len() - outcome.trained,
        plan.out.display()
    );
    Ok(exit::OK)
}
