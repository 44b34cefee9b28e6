//! Command-line interface: parse → validated experiment → run. `main` only maps the
//! returned error to a message and an exit code.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use clap::{Args, Parser, Subcommand};

use crate::agents;
use crate::app::jobs::Executor;
use crate::app::recording::{EpisodeSelection, Recorder};
use crate::app::run_dir::{self, RunDir, SHIPPED_ROOT, Status};
use crate::app::{bench, figures, results, train};
use crate::error::exit;
use crate::error::{Error, Result};
use crate::experiment::{self, Experiment};
use crate::protocol::draws;

/// UAS obstacle-avoidance workbench: the paper's cases as experiments, PPO, evaluation,
/// recordings.
#[derive(Debug, Parser)]
#[command(name = "workbench", version)]
pub struct Cli {
    /// Folder searched for `<experiment>.toml` before the built-in cases.
    #[arg(long, global = true, default_value = "experiments")]
    pub(crate) experiments_dir: PathBuf,
    /// No progress output.
    #[arg(long, short, global = true)]
    pub(crate) quiet: bool,
    #[command(subcommand)]
    pub(crate) command: Command,
}

#[derive(Debug, Subcommand)]
pub(crate) enum Command {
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
    /// The results table of the shipped runs (every seed, final and best-validation policy,
    /// baselines flown now), as Markdown.
    Results(ResultsArgs),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Write a trained policy as `policy.safetensors` (weights, PyTorch layout) and
    /// `policy.json` (normaliser, layer layout, action scale) for other runtimes.
    Export(ExportArgs),
}

#[derive(Debug, Args)]
pub(crate) struct ExportArgs {
    /// A run directory (its `checkpoint.ckpt`) or a checkpoint file in one (e.g. `best.ckpt`).
    pub(crate) run: PathBuf,
    /// Output folder (created; the two files are replaced if there).
    #[arg(long)]
    pub(crate) out: PathBuf,
}

#[derive(Debug, Args)]
pub(crate) struct CompareArgs {
    /// Experiment (optional with --variants, whose file names it).
    pub(crate) experiment: Option<String>,
    /// A variant `NAME:key=value[,key=value…]` of any experiment fields (repeatable);
    /// a bare `NAME` is the experiment unchanged.
    #[arg(long = "variant", value_name = "SPEC")]
    pub(crate) variants: Vec<String>,
    /// A variants file (see `experiments/variants/`).
    #[arg(long = "variants", value_name = "FILE")]
    pub(crate) variants_file: Option<PathBuf>,
    /// Seeds per variant (1..=K).
    #[arg(long, default_value_t = 3, allow_hyphen_values = true, value_parser = whole_u64)]
    pub(crate) seeds: u64,
    /// Training steps per run (overrides `run.total_timesteps`).
    #[arg(long, allow_hyphen_values = true, value_parser = whole_u64)]
    pub(crate) steps: Option<u64>,
    #[command(flatten)]
    pub(crate) executor: ExecutorArgs,
    /// Output folder (default `recordings/compare/<experiment>-<variants file stem>`).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Override a field for every variant (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
}

/// Where a study's trainings run (`compare`, `run --seeds`).
#[derive(Debug, Args)]
pub(crate) struct ExecutorArgs {
    /// `local`: child processes on this machine. `slurm`: one Slurm job array, one task per
    /// run; the output folder, this binary and the experiment files must be on a
    /// filesystem the cluster's nodes share.
    #[arg(long, value_enum, default_value_t = Executor::Local)]
    pub(crate) executor: Executor,
    /// Training processes at once: on this machine (local executor; default: the number
    /// of cores), or the array's limit of running tasks (Slurm; default: no limit).
    #[arg(long, allow_hyphen_values = true, value_parser = whole_usize)]
    pub(crate) jobs: Option<usize>,
    /// Print what would run (the plan; for Slurm also the sbatch command and the batch
    /// script) and start or submit nothing.
    #[arg(long)]
    pub(crate) dry_run: bool,
    /// Slurm: submit and return instead of following the array; the same command run
    /// again later collects what has finished (and submits only what is missing).
    #[arg(long)]
    pub(crate) no_wait: bool,
    /// Slurm partition (default: the cluster's default partition).
    #[arg(long)]
    pub(crate) partition: Option<String>,
    /// Slurm time limit per task (`MM`, `HH:MM:SS`, `D-HH:MM`, …).
    #[arg(long)]
    pub(crate) time: Option<String>,
    /// Slurm memory per task (`4G`, `500M`, …).
    #[arg(long)]
    pub(crate) mem: Option<String>,
    /// Slurm CPUs per task; each training's `run.threads` unless set [default: 1].
    #[arg(long)]
    pub(crate) cpus_per_task: Option<usize>,
    /// Slurm: seconds before the time limit at which a task checkpoints and requeues
    /// itself [default: 120].
    #[arg(long, value_name = "SECONDS")]
    pub(crate) checkpoint_warning: Option<u64>,
    /// A further sbatch option, passed as given, e.g. `--sbatch-arg=--qos=long`
    /// (repeatable).
    #[arg(long = "sbatch-arg", value_name = "ARG", allow_hyphen_values = true)]
    pub(crate) sbatch_args: Vec<String>,
}

impl ExecutorArgs {
    /// The runner and each training's `run.threads`, after checking that Slurm's options
    /// are given only to the Slurm executor.
    fn runner(
        &self,
        quiet: bool,
        name: &str,
        out: &Path,
    ) -> Result<(Box<dyn crate::app::jobs::Runner>, usize)> {
        use crate::app::jobs::{LocalRunner, SlurmOptions, SlurmRunner};
        let exe = std::env::current_exe()
            .map_err(|e| Error::Runtime(format!("locating the workbench binary: {e}")))?;
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        match self.executor {
            Executor::Local => {
                let slurm_only = [
                    ("--no-wait", self.no_wait),
                    ("--partition", self.partition.is_some()),
                    ("--time", self.time.is_some()),
                    ("--mem", self.mem.is_some()),
                    ("--cpus-per-task", self.cpus_per_task.is_some()),
                    ("--checkpoint-warning", self.checkpoint_warning.is_some()),
                    ("--sbatch-arg", !self.sbatch_args.is_empty()),
                ];
                if let Some((flag, _)) = slurm_only.iter().find(|(_, given)| *given) {
                    return Err(Error::Usage(format!(
                        "{flag} applies to --executor slurm only"
                    )));
                }
                let jobs = self.jobs.unwrap_or(cores);
                if jobs == 0 {
                    return Err(Error::Usage("--jobs must be >= 1".into()));
                }
                let runner = LocalRunner { exe, jobs, quiet };
                Ok((Box::new(runner), (cores / jobs).max(1)))
            }
            Executor::Slurm => {
                if self.jobs == Some(0) {
                    return Err(Error::Usage("--jobs must be >= 1".into()));
                }
                let d = SlurmOptions::default();
                let opts = SlurmOptions {
                    partition: self.partition.clone(),
                    time: self.time.clone(),
                    mem: self.mem.clone(),
                    cpus_per_task: self.cpus_per_task.unwrap_or(d.cpus_per_task),
                    warning_s: self.checkpoint_warning.unwrap_or(d.warning_s),
                    sbatch_args: self.sbatch_args.clone(),
                    wait: !self.no_wait,
                    max_running: self.jobs,
                    poll_s: std::env::var("WORKBENCH_SLURM_POLL_S")
                        .ok()
                        .and_then(|v| v.parse().ok())
                        .unwrap_or(d.poll_s),
                };
                opts.validate()?;
                let threads = opts.cpus_per_task;
                let runner = SlurmRunner {
                    exe,
                    name: format!("workbench-{name}"),
                    state_dir: out.join("slurm"),
                    opts,
                    quiet,
                };
                Ok((Box::new(runner), threads))
            }
        }
    }
}

#[derive(Debug, Args)]
pub(crate) struct FiguresArgs {
    /// Only the figures of this experiment.
    #[arg(long)]
    pub(crate) experiment: Option<String>,
    /// Output folder.
    #[arg(long, default_value = "figures")]
    pub(crate) out: PathBuf,
    /// Run directories (or folders holding them) to draw from; default: the shipped
    /// reference runs in `experiments/trained/`.
    #[arg(long, num_args = 1..)]
    pub(crate) runs: Vec<PathBuf>,
}

#[derive(Debug, Args)]
pub(crate) struct ResultsArgs {
    /// Only these experiments (default: the six paper cases).
    #[arg(long = "experiment", value_name = "NAME")]
    pub(crate) experiments: Vec<String>,
    /// Folder of the runs, `<root>/<experiment>/seed<k>/`.
    #[arg(long, default_value = SHIPPED_ROOT)]
    pub(crate) root: PathBuf,
    /// Replace the table between the results markers of this Markdown file (the README)
    /// instead of printing it.
    #[arg(long, value_name = "FILE")]
    pub(crate) update: Option<PathBuf>,
}

/// Options shared by commands that load an experiment.
#[derive(Debug, Args)]
pub(crate) struct ExperimentArgs {
    /// Experiment name (see `workbench list`) or path to a TOML file.
    pub(crate) experiment: String,
    /// Override a field, e.g. `--set reward.c_g=0.01` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
}

/// Live viewing, named as in rerun's own `RerunArgs`; the `.rrd` file is written either way.
#[derive(Debug, Args)]
pub(crate) struct ViewerArgs {
    /// Also stream the recording as it is written to a running rerun viewer (`rerun`, or
    /// any rerun gRPC proxy) at URL; a viewer that is absent or goes away never stops or
    /// slows the work.
    #[arg(long, value_name = "URL", num_args = 0..=1,
          default_missing_value = crate::app::recording::live::DEFAULT_URL)]
    pub(crate) connect: Option<String>,
    /// Start a rerun viewer (the `rerun` binary on PATH, e.g. from `pip install
    /// rerun-sdk==0.36.3`) and stream the recording to it as it is written.
    #[arg(long, conflicts_with = "connect")]
    pub(crate) spawn: bool,
}

impl ViewerArgs {
    fn live(&self) -> Result<crate::app::recording::live::LiveView> {
        use crate::app::recording::live::LiveView;
        match (&self.connect, self.spawn) {
            (Some(url), _) => LiveView::connect(url),
            (None, true) => Ok(LiveView::Spawn),
            (None, false) => Ok(LiveView::Off),
        }
    }
}

#[derive(Debug, Args)]
pub(crate) struct RunArgs {
    #[command(flatten)]
    pub(crate) exp: ExperimentArgs,
    #[command(flatten)]
    pub(crate) viewer: ViewerArgs,
    /// Total environment steps (overrides `run.total_timesteps`).
    #[arg(long, allow_hyphen_values = true, value_parser = whole_u64)]
    pub(crate) steps: Option<u64>,
    /// Seed of the networks, the action sampling and the training environments.
    #[arg(long, default_value_t = 1, conflicts_with_all = ["resume", "seeds"], allow_hyphen_values = true, value_parser = whole_u64)]
    pub(crate) seed: u64,
    /// Run directory (default: `recordings/<experiment>/seed<S>-<time>`); must be new or
    /// empty. With --seeds: the study's folder (default
    /// `recordings/<experiment>/seeds<LIST>`), one `seed<k>/` run directory per seed.
    #[arg(long, conflicts_with = "resume")]
    pub(crate) out: Option<PathBuf>,
    /// Continue the run in this directory from its checkpoint.
    #[arg(long)]
    pub(crate) resume: Option<PathBuf>,
    /// With --out: safe to run again. A folder holding this run (same experiment,
    /// overrides and seed) unfinished is resumed from its checkpoint, a completed one is
    /// left as it is, and one a run left before its first checkpoint starts afresh.
    #[arg(long = "continue", requires = "out", conflicts_with_all = ["resume", "seeds"])]
    pub(crate) continue_run: bool,
    /// Train one run per seed (`1-10`, `1,3,5-7`) on an executor (--executor), then
    /// write the study's table (success with Wilson intervals, mean ± sd over seeds).
    #[arg(long, value_name = "LIST", conflicts_with = "resume")]
    pub(crate) seeds: Option<String>,
    #[command(flatten)]
    pub(crate) executor: ExecutorArgs,
    /// Also run the test protocol at every validation point and log its count in
    /// `eval_log.csv` (learning curves of the test protocol; never used for selection).
    #[arg(long)]
    pub(crate) test_curve: bool,
}

#[derive(Debug, Args)]
pub(crate) struct EvalArgs {
    #[command(flatten)]
    pub(crate) exp: ExperimentArgs,
    /// A baseline (`straight`, `velocity_obstacle`), or a trained policy: a run directory or
    /// a checkpoint file. Default: the experiment's shipped policy
    /// (`experiments/trained/<experiment>/`).
    #[arg(long)]
    pub(crate) policy: Option<String>,
    /// Output folder (default: `recordings/<experiment>/eval-<policy>`, suffixed if taken).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Record only these episodes step by step in `eval.rrd`: `failures`, or indices such
    /// as `3,17,200-210` (default: all). The overview of every trajectory stays.
    #[arg(long, value_name = "EPISODES")]
    pub(crate) record: Option<String>,
    /// Run the test protocol N times with fresh randomness (other intruder scenarios,
    /// position noise, action samples; seeds `evaluation.seed + k·2⁴⁰`, draw 1 is the
    /// protocol itself) and write the spread of the counts to `eval_draws.json`. The summary
    /// and the recording stay the test protocol's.
    #[arg(long, value_name = "N", default_value_t = 1, allow_hyphen_values = true, value_parser = whole_usize)]
    pub(crate) draws: usize,
    #[command(flatten)]
    pub(crate) viewer: ViewerArgs,
}

#[derive(Debug, Subcommand)]
pub(crate) enum BenchCommand {
    /// Environment steps per second, single thread, straight policy, every experiment
    /// (the experiments folder's files and the built-in cases).
    Env {
        /// Steps per experiment.
        #[arg(long, default_value_t = 2_000_000, allow_hyphen_values = true, value_parser = whole_u64)]
        steps: u64,
        /// Only this experiment.
        #[arg(long)]
        experiment: Option<String>,
    },
    /// PPO training throughput and where its time goes, with the experiment's schedule.
    Train {
        /// Experiment whose training schedule is measured.
        #[arg(long, default_value = "moving_stochastic")]
        experiment: String,
        /// Measured iterations (after one warm-up iteration).
        #[arg(long, default_value_t = 3, allow_hyphen_values = true, value_parser = whole_usize)]
        iterations: usize,
        /// Override a field, e.g. `--set run.threads=1` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Size and write time of an evaluation's recording (the step-by-step episodes that
    /// `run.rrd` and `eval.rrd` end with), from the experiment's test protocol.
    Record {
        /// Experiment whose protocol is flown and recorded.
        #[arg(long, default_value = "moving_stochastic")]
        experiment: String,
        /// Policy (baseline, run directory or checkpoint); default: the shipped policy.
        #[arg(long)]
        policy: Option<String>,
        /// Timed repetitions (the median is reported).
        #[arg(long, default_value_t = 3, allow_hyphen_values = true, value_parser = whole_usize)]
        repeats: usize,
    },
}

fn load(dir: &Path, args: &ExperimentArgs) -> Result<Arc<Experiment>> {
    experiment::load(&args.experiment, dir, &args.set).map(Arc::new)
}

/// Runs a parsed command line; returns the process exit code (`main` maps errors).
pub fn execute(cli: Cli) -> Result<i32> {
    match &cli.command {
        Command::List => cmd_list(&cli),
        Command::Run(args) => cmd_run(&cli, args),
        Command::Eval(args) => cmd_eval(&cli, args),
        Command::Compare(args) => cmd_compare(&cli, args),
        Command::Figures(args) => cmd_figures(&cli, args),
        Command::Results(args) => cmd_results(&cli, args),
        Command::Bench(b) => cmd_bench(&cli, b),
        Command::Export(args) => cmd_export(&cli, args),
    }
}

fn cmd_export(cli: &Cli, args: &ExportArgs) -> Result<i32> {
    let written = crate::app::export::export(&args.run, &args.out)?;
    if !cli.quiet {
        println!(
            "wrote {} ({} tensors) and {}",
            written.weights.display(),
            written.tensors,
            written.description.display()
        );
    }
    Ok(exit::OK)
}

fn cmd_results(cli: &Cli, args: &ResultsArgs) -> Result<i32> {
    let names: Vec<String> = if args.experiments.is_empty() {
        experiment::BUILTIN
            .iter()
            .map(|(n, _)| n.to_string())
            .collect()
    } else {
        args.experiments.clone()
    };
    let exps = names
        .iter()
        .map(|n| experiment::load(n, &cli.experiments_dir, &[]).map(Arc::new))
        .collect::<Result<Vec<_>>>()?;
    let old = match &args.update {
        Some(f) => {
            let text = std::fs::read_to_string(f).map_err(|e| Error::io(f, e))?;
            if results::update(&text, "").is_none() {
                return Err(Error::Usage(format!(
                    "{} lacks the results markers `{}` … `{}`",
                    f.display(),
                    results::MARKERS[0],
                    results::MARKERS[1]
                )));
            }
            Some((f, text))
        }
        None => None,
    };
    let table = results::markdown(&exps, &args.root)?;
    match old {
        Some((f, text)) => {
            let new = results::update(&text, &table).expect("markers checked");
            crate::app::output::atomic_write(f, new.as_bytes())?;
            if !cli.quiet {
                println!("results table written into {}", f.display());
            }
        }
        None => print!("{table}"),
    }
    Ok(exit::OK)
}

fn cmd_list(cli: &Cli) -> Result<i32> {
    for (name, summary) in experiment::list(&cli.experiments_dir) {
        match summary {
            Ok(s) => println!("{name:<30} {s}"),
            Err(e) => println!("{name:<30} (invalid: {e})"),
        }
    }
    Ok(exit::OK)
}

fn cmd_bench(cli: &Cli, b: &BenchCommand) -> Result<i32> {
    match b {
        BenchCommand::Train {
            experiment,
            iterations,
            set,
        } => {
            let exp = experiment::load(experiment, &cli.experiments_dir, set).map(Arc::new)?;
            let b = bench::train(&exp, (*iterations).max(1))?;
            println!("{}", b.report());
        }
        BenchCommand::Record {
            experiment,
            policy,
            repeats,
        } => {
            let exp = experiment::load(experiment, &cli.experiments_dir, &[]).map(Arc::new)?;
            let chosen = policy_or_shipped(policy.as_deref(), &exp)?;
            let (mut p, _) = run_dir::resolve_policy(&chosen, &exp, None)?;
            let b = bench::record(&exp, p.as_mut(), (*repeats).max(1))?;
            println!("{}", b.report());
        }
        BenchCommand::Env { steps, experiment } => {
            if *steps == 0 {
                return Err(Error::Usage("--steps must be >= 1".into()));
            }
            let names: Vec<String> = match experiment {
                Some(n) => vec![n.clone()],
                None => experiment::available(&cli.experiments_dir),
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
        }
    }
    Ok(exit::OK)
}

/// The policy named on the command line, or the experiment's shipped one.
fn policy_or_shipped(spec: Option<&str>, exp: &Experiment) -> Result<String> {
    match spec {
        Some(p) => Ok(p.to_string()),
        None => run_dir::shipped_policy(Path::new(SHIPPED_ROOT), &exp.scenario.name)
            .map(|d| d.path().display().to_string())
            .ok_or_else(|| {
                Error::Usage(format!(
                    "no shipped policy for `{}` in {SHIPPED_ROOT}/; pass --policy BASELINE|RUN_DIR \
                     (baselines: {})",
                    exp.scenario.name,
                    agents::baseline_names()
                ))
            }),
    }
}

fn cmd_eval(cli: &Cli, args: &EvalArgs) -> Result<i32> {
    let exp = load(&cli.experiments_dir, &args.exp)?;
    let chosen = policy_or_shipped(args.policy.as_deref(), &exp)?;
    let selection = match &args.record {
        Some(spec) => EpisodeSelection::parse(spec, exp.scenario.protocol_episodes())
            .map_err(|m| Error::Usage(format!("--record {spec}: {m}")))?,
        None => EpisodeSelection::All,
    };
    if args.draws == 0 || args.draws > draws::MAX_DRAWS {
        return Err(Error::Usage(format!(
            "--draws {}: must be within [1, {}]",
            args.draws,
            draws::MAX_DRAWS
        )));
    }
    if args.draws > 1 && !draws::is_random(&exp) {
        return Err(Error::Usage(format!(
            "--draws {}: the test protocol of `{}` has no randomness (fixed starts, mean \
             actions, no position noise, no intruders): every draw is the same",
            args.draws, exp.scenario.name
        )));
    }
    let live = args.viewer.live()?;
    let (mut policy, label) = run_dir::resolve_policy(&chosen, &exp, None)?;
    let (out, _lock) = RunDir::create_eval(&exp.scenario.name, &label, args.out.as_deref())?;
    let (all, summary, episodes) =
        draws::evaluate_draws(&exp, policy.as_mut(), args.draws, |k, s| {
            if args.draws > 1 && !cli.quiet {
                eprintln!(
                    "draw {}/{}: {} / {} successes",
                    k + 1,
                    args.draws,
                    s.successes,
                    s.episodes
                );
            }
        });
    println!("{}", summary.table());
    if args.draws > 1 {
        println!("{}", all.table());
        crate::app::output::write_json(&out.eval_draws(), &all)?;
    }
    crate::app::output::write_json(&out.eval(), &summary)?;
    let mut recorder = Recorder::create(&out.eval_recording(), &exp, false, &live)?;
    recorder.log_selected_episodes(&exp, &episodes, &selection)?;
    recorder.finish()?;
    if !cli.quiet {
        println!("summary written to {}", out.eval().display());
    }
    Ok(exit::OK)
}

/// What `run` starts from.
enum Start {
    /// A new run.
    Fresh,
    /// `--resume DIR`, or `--continue` finding an unfinished run in `--out`.
    Resume(PathBuf),
}

fn cmd_run(cli: &Cli, args: &RunArgs) -> Result<i32> {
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
    let steps_override = args.steps.map(|n| format!("run.total_timesteps={n}"));
    let start = match (&args.resume, args.continue_run, &args.out) {
        (Some(path), _, _) => Start::Resume(path.clone()),
        (None, true, Some(out)) => {
            let dir = RunDir::at(out);
            if dir.has_checkpoint() || dir.is_completed() {
                let mut set = args.exp.set.clone();
                set.extend(steps_override.clone());
                let mut asked = experiment::load(&args.exp.experiment, &cli.experiments_dir, &set)?;
                let stored = dir.read_experiment()?;
                // The update's thread count never changes results: a study may continue
                // a run with another share of the cores.
                asked.run.threads = stored.run.threads;
                let seed = dir.read_summary().map(|s| s.seed).ok();
                if asked.to_toml() != stored.to_toml() || seed.is_some_and(|s| s != args.seed) {
                    return Err(Error::Usage(format!(
                        "{} holds another run (its config.toml or seed differ from this \
                         command's): --continue only continues the same run",
                        out.display()
                    )));
                }
                if dir.is_completed() {
                    if !cli.quiet {
                        println!("{} is complete already: nothing to do", out.display());
                    }
                    return Ok(exit::OK);
                }
                Start::Resume(out.clone())
            } else {
                dir.clear_unstarted()?;
                Start::Fresh
            }
        }
        _ => Start::Fresh,
    };
    let resumed_by_continue = args.continue_run;
    let (exp, trainer, history, dir, _lock) = match start {
        Start::Resume(path) => {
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
            let exp = Arc::new(experiment::from_source(&src, steps_override.as_slice())?);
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
            match args.steps {
                Some(n) if n < trained || (n == trained && dir.is_completed()) => {
                    return Err(Error::Usage(format!(
                        "{} has trained {trained} steps already: --steps {n} would not extend it \
                         (pass more than {trained})",
                        path.display()
                    )));
                }
                Some(n) if dir.is_completed() && !cli.quiet => println!(
                    "extending the completed run {} from {trained} to {n} steps \
                     (its summaries will be rewritten at the end)",
                    path.display()
                ),
                None if dir.is_completed() => {
                    return Err(Error::Usage(format!(
                        "{} is a completed run ({trained} steps) and is never modified: pass \
                         --steps N with N above {trained} to extend it, or train a new run",
                        path.display()
                    )));
                }
                _ => {}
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
        Start::Fresh => {
            let mut set = args.exp.set.clone();
            set.extend(steps_override);
            let exp = Arc::new(experiment::load(
                &args.exp.experiment,
                &cli.experiments_dir,
                &set,
            )?);
            let (dir, lock) = RunDir::create(&exp, args.seed, args.out.as_deref())?;
            train::write_config(&dir, &exp)?;
            let trainer = crate::agents::new_trainer(&exp.train_setup(), args.seed);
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

fn cmd_figures(cli: &Cli, args: &FiguresArgs) -> Result<i32> {
    let roots = if args.runs.is_empty() {
        let shipped = PathBuf::from(SHIPPED_ROOT);
        if shipped.is_dir() {
            vec![shipped]
        } else {
            Vec::new()
        }
    } else {
        args.runs.clone()
    };
    let t0 = std::time::Instant::now();
    let cases = figures::discover(&roots)?;
    let report = figures::generate(
        &cases,
        &cli.experiments_dir,
        args.experiment.as_deref(),
        &args.out,
    )?;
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
        return Ok(exit::OK);
    }
    for (fig, why) in &report.skipped {
        eprintln!("not drawn: {fig}: {why}");
    }
    Err(Error::Runtime(format!(
        "{} figures lack data; pass --runs with run directories of those experiments",
        report.skipped.len()
    )))
}

fn cmd_compare(cli: &Cli, args: &CompareArgs) -> Result<i32> {
    use crate::app::compare::{self, ComparePlan};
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
    let out = args.out.clone().unwrap_or_else(|| {
        Path::new(run_dir::OUTPUT_ROOT)
            .join("compare")
            .join(format!("{experiment}-{label}"))
    });
    let plan = ComparePlan {
        experiment,
        experiments_dir: cli.experiments_dir.clone(),
        base_set,
        variants,
        seeds: (1..=args.seeds).collect(),
        steps: args.steps,
        out,
        quiet: cli.quiet,
        flat: false,
    };
    let name = format!("{}-{label}", plan.experiment);
    run_study(cli, &plan, &args.executor, &name)
}

/// `run --seeds`: one configuration over seeds, as a study of one variant.
fn cmd_study(cli: &Cli, args: &RunArgs, seeds: &str) -> Result<i32> {
    use crate::app::compare::{ComparePlan, Variant};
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
fn run_study(
    cli: &Cli,
    plan: &crate::app::compare::ComparePlan,
    executor: &ExecutorArgs,
    label: &str,
) -> Result<i32> {
    use crate::app::compare;
    let (runner, threads) = executor.runner(cli.quiet, label, &plan.out)?;
    if executor.dry_run {
        print!("{}", compare::dry_run(plan, runner.as_ref(), threads)?);
        return Ok(exit::OK);
    }
    let outcome = compare::compare(plan, runner.as_ref(), threads)?;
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

/// A whole number for a count, seed or budget flag. A negative value is read as a value,
/// not taken for a flag, so the message says what the value must be.
fn whole_u64(s: &str) -> std::result::Result<u64, String> {
    s.trim()
        .parse::<u64>()
        .map_err(|_| format!("`{s}` is not a whole number from 0 to {}", u64::MAX))
}

/// [`whole_u64`] for counts held in a `usize`.
fn whole_usize(s: &str) -> std::result::Result<usize, String> {
    whole_u64(s).and_then(|n| usize::try_from(n).map_err(|_| format!("`{s}` is too large")))
}
