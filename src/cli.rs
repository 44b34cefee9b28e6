//! Command-line interface: parse → validated experiment → run. `main` only maps the
//! returned error to a message and an exit code.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use clap::{Args, Parser, Subcommand};

use crate::error::{Error, Result};
use crate::experiment::{self, Experiment};
use crate::{bench, evaluation, output, policy, run};

#[derive(Debug, Parser)]
#[command(
    name = "workbench",
    version,
    about = "UAS obstacle-avoidance workbench: the paper's cases as experiments, PPO, evaluation, recordings"
)]
pub struct Cli {
    /// Folder searched for `<experiment>.toml` before the built-in cases.
    #[arg(long, global = true, default_value = "experiments")]
    pub experiments_dir: PathBuf,
    /// No progress output.
    #[arg(long, short, global = true)]
    pub quiet: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// List the experiments with one-line summaries.
    List,
    /// Train PPO on an experiment, then evaluate the policy with its protocol.
    Run(RunArgs),
    /// Evaluate a policy with the experiment's test protocol.
    Eval(EvalArgs),
    /// Compare reward-coefficient variants over seeds (each variant × seed an ordinary run).
    Compare(CompareArgs),
    /// Regenerate the paper's figures (PNG) and animated episodes (GIF).
    Figures(FiguresArgs),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Debug, Args)]
pub struct CompareArgs {
    /// Experiment (optional with --variants, whose file names it).
    pub experiment: Option<String>,
    /// A variant `NAME:key=value[,key=value…]` of `reward.*` / `ppo.*` fields (repeatable);
    /// a bare `NAME` is the experiment unchanged.
    #[arg(long = "variant", value_name = "SPEC")]
    pub variants: Vec<String>,
    /// A variants file (see `experiments/variants/`).
    #[arg(long = "variants", value_name = "FILE")]
    pub variants_file: Option<PathBuf>,
    /// Seeds per variant (1..=K).
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Training steps per run (overrides `ppo.total_timesteps`).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Training processes at once (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Output folder (default `recordings/compare/<experiment>-<variants file stem>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override a field for every variant (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

#[derive(Debug, Args)]
pub struct FiguresArgs {
    /// Only the figures of this experiment.
    #[arg(long)]
    pub experiment: Option<String>,
    /// Output folder.
    #[arg(long, default_value = "figures")]
    pub out: PathBuf,
    /// Run directories (or folders holding them) to draw from; default: the shipped
    /// reference runs in `experiments/trained/`.
    #[arg(long, num_args = 1..)]
    pub runs: Vec<PathBuf>,
}

/// Options shared by commands that load an experiment.
#[derive(Debug, Args)]
pub struct ExperimentArgs {
    /// Experiment name (see `workbench list`) or path to a TOML file.
    pub experiment: String,
    /// Override a field, e.g. `--set reward.c_g=0.01` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub exp: ExperimentArgs,
    /// Total environment steps (overrides `ppo.total_timesteps`).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Seed of the networks, the action sampling and the training environments.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Run directory (default: `recordings/<experiment>/seed<S>-<time>`); must be new or empty.
    #[arg(long, conflicts_with = "resume")]
    pub out: Option<PathBuf>,
    /// Continue the run in this directory from its checkpoint.
    #[arg(long)]
    pub resume: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    #[command(flatten)]
    pub exp: ExperimentArgs,
    /// `straight`, `orca`, or a trained policy: a run directory or a checkpoint file.
    /// Default: the experiment's shipped policy (`experiments/trained/<experiment>/`).
    #[arg(long)]
    pub policy: Option<String>,
    /// Output folder (default: `recordings/<experiment>/eval-<policy>`, suffixed if taken).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Environment steps per second, single thread, straight policy, every experiment.
    Env {
        /// Steps per experiment.
        #[arg(long, default_value_t = 2_000_000)]
        steps: u64,
        /// Only this experiment.
        #[arg(long)]
        experiment: Option<String>,
    },
    /// PPO training throughput and where its time goes, with the experiment's schedule.
    Train {
        #[arg(long, default_value = "moving_stochastic")]
        experiment: String,
        /// Measured iterations (after one warm-up iteration).
        #[arg(long, default_value_t = 3)]
        iterations: usize,
    },
}

fn load(dir: &Path, args: &ExperimentArgs) -> Result<Arc<Experiment>> {
    experiment::load(&args.experiment, dir, &args.set).map(Arc::new)
}

/// Runs a parsed command line; returns the process exit code.
pub fn run(cli: Cli) -> Result<i32> {
    match &cli.command {
        Command::List => {
            for (name, summary) in experiment::list(&cli.experiments_dir) {
                match summary {
                    Ok(s) => println!("{name:<30} {s}"),
                    Err(e) => println!("{name:<30} (invalid: {e})"),
                }
            }
            Ok(0)
        }
        Command::Run(args) => train(&cli, args),
        Command::Figures(args) => figures(&cli, args),
        Command::Compare(args) => compare(&cli, args),
        Command::Eval(args) => eval(&cli, args),
        Command::Bench(BenchCommand::Train {
            experiment,
            iterations,
        }) => {
            let exp = experiment::load(experiment, &cli.experiments_dir, &[]).map(Arc::new)?;
            let b = bench::train(&exp, (*iterations).max(1))?;
            println!("{}", b.report());
            Ok(0)
        }
        Command::Bench(BenchCommand::Env { steps, experiment }) => {
            if *steps == 0 {
                return Err(Error::Usage("--steps must be >= 1".into()));
            }
            let names: Vec<String> = match experiment {
                Some(n) => vec![n.clone()],
                None => experiment::BUILTIN
                    .iter()
                    .map(|(n, _)| n.to_string())
                    .collect(),
            };
            let exps = names
                .iter()
                .map(|n| experiment::load(n, &cli.experiments_dir, &[]).map(Arc::new))
                .collect::<Result<Vec<_>>>()?;
            println!(
                "{:<30} {:>12} {:>14} {:>14}",
                "experiment", "steps/s", "µs/step", "env µs/step"
            );
            for exp in &exps {
                let b = bench::env(exp, *steps);
                println!(
                    "{:<30} {:>12.0} {:>14.3} {:>14.3}",
                    b.experiment,
                    1e9 / b.ns_per_step,
                    b.ns_per_step / 1e3,
                    b.env_ns_per_step / 1e3
                );
            }
            Ok(0)
        }
    }
}

fn eval(cli: &Cli, args: &EvalArgs) -> Result<i32> {
    let exp = load(&cli.experiments_dir, &args.exp)?;
    let chosen = match &args.policy {
        Some(p) => p.clone(),
        None => crate::trained::shipped_policy(Path::new(crate::trained::TRAINED_DIR), &exp.name)
            .map(|p| p.display().to_string())
            .ok_or_else(|| {
                Error::Usage(format!(
                    "no shipped policy for `{}` in {}/; pass --policy straight|orca|RUN_DIR",
                    exp.name,
                    crate::trained::TRAINED_DIR
                ))
            })?,
    };
    let mut policy: Box<dyn policy::Policy> = if policy::BASELINES.contains(&chosen.as_str()) {
        policy::baseline(&chosen, &exp)?
    } else {
        Box::new(crate::ppo::PpoPolicy::load(Path::new(&chosen), &exp)?)
    };
    let policy_label = if policy::BASELINES.contains(&chosen.as_str()) {
        chosen.clone()
    } else {
        "ppo".to_string()
    };
    let out = match &args.out {
        Some(d) => d.clone(),
        None => output::fresh_dir(
            &Path::new("recordings")
                .join(&exp.name)
                .join(format!("eval-{policy_label}")),
        ),
    };
    output::prepare_dir(&out)?;
    let (summary, episodes) = evaluation::evaluate(&exp, policy.as_mut());
    println!("{}", summary.table());
    let path = out.join("eval_summary.json");
    output::write_json(&path, &summary)?;
    let mut recorder = crate::recording::Recorder::create(
        &out.join(crate::recording::EVAL_RECORDING),
        &exp,
        false,
    )?;
    recorder.log_episodes(&exp, &episodes)?;
    recorder.finish()?;
    if !cli.quiet {
        println!("summary written to {}", path.display());
    }
    Ok(0)
}

fn train(cli: &Cli, args: &RunArgs) -> Result<i32> {
    if args.steps == Some(0) {
        return Err(Error::Usage("--steps must be >= 1".into()));
    }
    let steps_override = args.steps.map(|n| format!("ppo.total_timesteps={n}"));
    let (exp, trainer, dir) = match &args.resume {
        Some(dir) => {
            if !args.exp.set.is_empty() {
                return Err(Error::Usage(
                    "--set cannot change a resumed run: it continues with its stored config.toml"
                        .into(),
                ));
            }
            let stored = run::stored_experiment(dir)?;
            let asked = experiment::locate(&args.exp.experiment, &cli.experiments_dir)
                .ok()
                .and_then(|src| experiment::from_source(&src, &[]).ok())
                .map(|e| e.name)
                .unwrap_or_else(|| args.exp.experiment.clone());
            if asked != stored.name {
                return Err(Error::Usage(format!(
                    "{} holds a run of `{}`, not `{asked}`",
                    dir.display(),
                    stored.name
                )));
            }
            let src = experiment::Source {
                origin: dir.join(run::CONFIG_FILE).display().to_string(),
                text: stored.to_toml(),
            };
            let exp = Arc::new(experiment::from_source(&src, steps_override.as_slice())?);
            let ckpt = dir.join(crate::ppo::policy::CHECKPOINT_FILE);
            let trainer = crate::ppo::Trainer::resume(exp.clone(), &ckpt)?;
            run::write_config(dir, &exp)?;
            (exp, trainer, dir.clone())
        }
        None => {
            let mut set = args.exp.set.clone();
            set.extend(steps_override);
            let exp = Arc::new(experiment::load(
                &args.exp.experiment,
                &cli.experiments_dir,
                &set,
            )?);
            let dir = run::new_run_dir(
                &exp,
                &run::RunOptions {
                    seed: args.seed,
                    out: args.out.clone(),
                },
            )?;
            run::write_config(&dir, &exp)?;
            let trainer = crate::ppo::Trainer::new(exp.clone(), args.seed);
            (exp, trainer, dir)
        }
    };
    if !cli.quiet {
        println!(
            "training {} for {} steps ({} envs × {} steps per rollout) into {}",
            exp.name,
            exp.ppo.total_timesteps,
            exp.ppo.num_envs,
            exp.ppo.num_steps,
            dir.display()
        );
    }
    let outcome = run::execute(exp, trainer, &dir, cli.quiet)?;
    match outcome.status {
        run::Status::Interrupted => {
            eprintln!(
                "interrupted: checkpoint and summary written to {}",
                outcome.dir.display()
            );
            Ok(130)
        }
        _ => {
            if let Some(eval) = &outcome.eval {
                println!("{}", eval.table());
            }
            println!("run written to {}", outcome.dir.display());
            Ok(0)
        }
    }
}

fn figures(cli: &Cli, args: &FiguresArgs) -> Result<i32> {
    let roots = if args.runs.is_empty() {
        let shipped = PathBuf::from(crate::trained::TRAINED_DIR);
        if shipped.is_dir() {
            vec![shipped]
        } else {
            Vec::new()
        }
    } else {
        args.runs.clone()
    };
    let t0 = std::time::Instant::now();
    let cases = crate::figures::discover(&roots)?;
    let report = crate::figures::generate(&cases, args.experiment.as_deref(), &args.out)?;
    if !cli.quiet {
        for p in &report.written {
            println!("wrote {}", p.display());
        }
        println!(
            "{} files in {:.1} s",
            report.written.len(),
            t0.elapsed().as_secs_f64()
        );
    }
    if report.skipped.is_empty() {
        return Ok(0);
    }
    for (fig, why) in &report.skipped {
        eprintln!("not drawn: {fig}: {why}");
    }
    Err(Error::Runtime(format!(
        "{} figures lack data; pass --runs with run directories of those experiments",
        report.skipped.len()
    )))
}

fn compare(cli: &Cli, args: &CompareArgs) -> Result<i32> {
    use crate::compare::{self, ComparePlan};
    let mut base_set = Vec::new();
    let mut variants = Vec::new();
    let mut label = "variants".to_string();
    let experiment = match &args.variants_file {
        Some(f) => {
            let (exp, set, vs) = compare::read_variants_file(f)?;
            if let Some(e) = &args.experiment
                && *e != exp
            {
                return Err(Error::Usage(format!(
                    "{} compares `{exp}`, not `{e}`",
                    f.display()
                )));
            }
            base_set = set;
            variants = vs;
            label = f
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or(label);
            exp
        }
        None => args.experiment.clone().ok_or_else(|| {
            Error::Usage("compare: name an experiment or pass --variants FILE".into())
        })?,
    };
    base_set.extend(args.set.iter().cloned());
    for v in &args.variants {
        variants.push(compare::parse_variant(v)?);
    }
    let jobs = args.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    let out = args.out.clone().unwrap_or_else(|| {
        Path::new("recordings")
            .join("compare")
            .join(format!("{experiment}-{label}"))
    });
    let plan = ComparePlan {
        experiment,
        experiments_dir: cli.experiments_dir.clone(),
        base_set,
        variants,
        seeds: args.seeds,
        steps: args.steps,
        jobs,
        out,
        quiet: cli.quiet,
    };
    let (results, trained) = compare::compare(&plan)?;
    let skipped = results.len() - trained;
    println!(
        "{}",
        std::fs::read_to_string(plan.out.join("comparison.md"))
            .map_err(|e| Error::io(plan.out.join("comparison.md"), e))?
    );
    println!(
        "{} runs trained, {} already complete (skipped); outputs in {}",
        trained,
        skipped,
        plan.out.display()
    );
    Ok(0)
}
