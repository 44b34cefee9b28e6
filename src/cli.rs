//! Command-line interface: parse → validated experiment → run. `main` only maps the
//! returned error to a message and an exit code.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use clap::{Args, Parser, Subcommand};

use crate::error::{Error, Result};
use crate::experiment::{self, Experiment};
use crate::{bench, evaluation, output, policy};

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
    /// Evaluate a policy with the experiment's test protocol.
    Eval(EvalArgs),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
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
pub struct EvalArgs {
    #[command(flatten)]
    pub exp: ExperimentArgs,
    /// `straight` or `orca`.
    #[arg(long)]
    pub policy: String,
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
        Command::Eval(args) => eval(&cli, args),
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
    let mut policy = policy::baseline(&args.policy, &exp)?;
    let out = match &args.out {
        Some(d) => d.clone(),
        None => output::fresh_dir(
            &Path::new("recordings")
                .join(&exp.name)
                .join(format!("eval-{}", args.policy)),
        ),
    };
    output::prepare_dir(&out)?;
    let (summary, _episodes) = evaluation::evaluate(&exp, policy.as_mut());
    println!("{}", summary.table());
    let path = out.join("eval_summary.json");
    output::write_json(&path, &summary)?;
    if !cli.quiet {
        println!("summary written to {}", path.display());
    }
    Ok(0)
}
