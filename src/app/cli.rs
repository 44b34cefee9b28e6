//! Command-line interface: parse → validated experiment → run. `main` only maps the
//! returned error to a message and an exit code.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use clap::{Args, Parser, Subcommand};

use crate::app::commands;
use crate::app::jobs::Executor;
use crate::app::run_dir::SHIPPED_ROOT;
use crate::error::{Error, Result};
use crate::experiment::{self, Experiment};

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
    /// Train on an experiment with its algorithm (`[algorithm] kind`, PPO by default), then
    /// evaluate the policy with its protocol.
    Run(RunArgs),
    /// Evaluate a policy with the experiment's test protocol.
    Eval(EvalArgs),
    /// Compare variants — any fields of the experiment — over seeds (each variant × seed an
    /// ordinary run).
    Compare(CompareArgs),
    /// Regenerate the paper's figures (PNG) and animated episodes (GIF).
    Figures(FiguresArgs),
    /// The results table of the shipped runs (every seed, final and best-validation policy,
    /// baselines flown now), as Markdown.
    Results(ResultsArgs),
    /// Safety assessment: policies against the unequipped reference on a large paired
    /// encounter set (risk ratio, loss-of-well-clear ratio, rates with intervals), as a
    /// report.
    Assess(AssessArgs),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Write a trained policy as `policy.safetensors` (weights, PyTorch layout) and
    /// `policy.json` (normaliser, layer layout, action scale) for other runtimes.
    Export(ExportArgs),
    /// Write the generated reference pages (every experiment-file field, every command and
    /// flag, the training-log metrics) from the code's own definitions.
    Reference(ReferenceArgs),
}

/// `workbench reference`.
#[derive(Debug, Args)]
pub(crate) struct ReferenceArgs {
    /// Folder of the pages.
    #[arg(long, default_value = "docs/src/reference")]
    pub(crate) out: PathBuf,
    /// Write nothing: fail (exit 1) naming the pages that differ from what the code
    /// generates.
    #[arg(long)]
    pub(crate) check: bool,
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
    pub(crate) fn runner(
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
    /// Instead of printing the table, replace the tables between the results markers of these
    /// Markdown files (without a file: the book's results page `docs/src/results.md`, with the
    /// full table, and the README, with the summary; and, without `--experiment`, the robust
    /// policies' page `docs/src/results-robust.md` with the robust experiments' tables and
    /// the multi-agent page `docs/src/results-multi.md` with the multi-agent scenarios').
    #[arg(long, value_name = "FILE", num_args = 0..)]
    pub(crate) update: Option<Vec<PathBuf>>,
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
    pub(crate) fn live(&self) -> Result<crate::app::recording::live::LiveView> {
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
pub(crate) struct AssessArgs {
    #[command(flatten)]
    pub(crate) exp: ExperimentArgs,
    /// A policy to assess (repeatable): a baseline, a run directory or a checkpoint file.
    /// Default: the experiment's shipped policy and `velocity_obstacle`.
    #[arg(long = "policy", value_name = "POLICY")]
    pub(crate) policies: Vec<String>,
    /// The unequipped reference every ratio is taken against (any policy).
    #[arg(long, default_value = "straight")]
    pub(crate) reference: String,
    /// Encounters (each flown by the reference and by every policy, same seeds).
    #[arg(long, default_value_t = crate::app::commands::assess::DEFAULT_ENCOUNTERS, allow_hyphen_values = true, value_parser = whole_u64)]
    pub(crate) encounters: u64,
    /// A path departing from the reference's by more than this (m, at the same step) on an
    /// encounter the reference flew without losing well clear is an unnecessary manoeuvre.
    #[arg(long = "deviation-m", value_name = "M", default_value_t = crate::app::commands::assess::DEFAULT_DEVIATION_M, allow_hyphen_values = true)]
    pub(crate) deviation_m: f64,
    /// Also write every flight as a row of `encounters.arrow` (Arrow IPC, zstd).
    #[arg(long)]
    pub(crate) rows: bool,
    /// Stress-test the first policy on this many encounters it flies clean: a tree search
    /// for each one's most likely failure, the cross-entropy method's failure probability,
    /// plain Monte Carlo beside them; the failures in `failures.rrd` and `failures.png`.
    #[arg(long, value_name = "N", default_value_t = 0, allow_hyphen_values = true, value_parser = whole_usize)]
    pub(crate) stress: usize,
    /// The tree search's episodes per stressed encounter.
    #[arg(long, value_name = "E", default_value_t = 1000, allow_hyphen_values = true, value_parser = whole_usize)]
    pub(crate) stress_episodes: usize,
    /// Episodes a stressed encounter must fly clean first (its flight in the assessment,
    /// then plain Monte Carlo): 1 takes every encounter the policy flies clean; 1000 only
    /// those where it fails less often than about one in a thousand.
    #[arg(long, value_name = "E", default_value_t = 1, allow_hyphen_values = true, value_parser = whole_usize)]
    pub(crate) stress_screen: usize,
    /// With --stress: search the encounters' reset draws too (the start where the case draws
    /// it from a box, the intruders' headings), not only the per-step disturbances; each
    /// encounter then keeps only its intruders' origins.
    #[arg(long)]
    pub(crate) stress_resets: bool,
    /// Plain Monte Carlo episodes per stressed encounter.
    #[arg(long, value_name = "M", default_value_t = 10_000, allow_hyphen_values = true, value_parser = whole_usize)]
    pub(crate) monte_carlo: usize,
    /// With --stress and two policies: also the most likely draws where the first fails and
    /// the second flies clean, and the other way round.
    #[arg(long)]
    pub(crate) differential: bool,
    /// A robustness suite (`experiments/suites/<experiment>.toml`): every policy and the
    /// reference on each shifted case's test protocol, a table with intervals and paired
    /// tests, and a figure of success against each shift's magnitude.
    #[arg(long, value_name = "FILE")]
    pub(crate) suite: Option<PathBuf>,
    /// Episodes per shifted case of the suite: 0 (the default) flies each case's test
    /// protocol; N flies N seeded episodes of its reset distribution instead (random
    /// boundary starts on the static cases, randomised origins on a one-encounter case),
    /// without disturbances.
    #[arg(long, value_name = "N", default_value_t = 0, allow_hyphen_values = true, value_parser = whole_usize)]
    pub(crate) suite_episodes: usize,
    /// Output folder (default: `recordings/<experiment>/assess`, suffixed if taken).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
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

pub(crate) fn load(dir: &Path, args: &ExperimentArgs) -> Result<Arc<Experiment>> {
    experiment::load(&args.experiment, dir, &args.set).map(Arc::new)
}

/// Runs a parsed command line; returns the process exit code (`main` maps errors).
pub fn execute(cli: Cli) -> Result<i32> {
    match &cli.command {
        Command::List => commands::outputs::cmd_list(&cli),
        Command::Run(args) => commands::run::cmd_run(&cli, args),
        Command::Eval(args) => commands::eval::cmd_eval(&cli, args),
        Command::Compare(args) => commands::compare::cmd_compare(&cli, args),
        Command::Figures(args) => commands::outputs::cmd_figures(&cli, args),
        Command::Results(args) => commands::outputs::cmd_results(&cli, args),
        Command::Assess(args) => commands::assess::cmd_assess(&cli, args),
        Command::Bench(b) => commands::bench::cmd_bench(&cli, b),
        Command::Export(args) => commands::outputs::cmd_export(&cli, args),
        Command::Reference(args) => commands::outputs::cmd_reference(&cli, args),
    }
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
