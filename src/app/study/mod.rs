//! Studies: `workbench compare` — variants (any fields of the experiment: reward, schedule,
//! algorithm, network, scenario) × seeds, each an ordinary run directory trained by its own
//! `workbench run` process, scored with the experiment's protocol, never with the training
//! reward, which the variants may change — and `workbench run --seeds`, the same study with
//! one configuration. The study owns its outputs: the table (`table.rs`), the figures
//! (`figures.rs`) and the recording (`recording.rs`). The processes run
//! on an executor (`crate::app::jobs`): this machine, or a Slurm cluster.
//!
//! Output folder:
//!
//! | path | what |
//! | --- | --- |
//! | `<variant>/seed<k>/` | the run directory of one variant and seed (`seed<k>/` for `run --seeds`) |
//! | `<variant>/seed<k>.log` | that run's output (`seed<k>.log`) |
//! | `slurm/` | the Slurm executor's scripts and submissions (`--executor slurm`) |
//! | `comparison.md`, `comparison.csv` | the table |
//! | `reward_curves.png` | episode reward mean per variant, mean and min–max band over seeds |
//! | `success_min_separation.png` | success rate per run, and the per-episode minimum separations |
//! | `comparison.rrd` | every variant's training curves, one blueprint |

pub(crate) mod figures;
pub(crate) mod recording;
pub(crate) mod table;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

pub use table::{Row, table};

use crate::agents::log::LogRow;
use crate::app::jobs::{Job, Outcome as JobsOutcome, Runner};
use crate::app::output::{atomic_write, prepare_dir};
use crate::app::run_dir::RunDir;
use crate::error::{Error, Result};
use crate::experiment;
use crate::protocol::Summary;

/// One variant: a name and `key=value` overrides of any fields of the experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    /// Folder name and table label.
    pub name: String,
    /// `key=value` overrides.
    pub set: Vec<String>,
}

/// Parses `NAME:key=value[,key=value…]` (a bare `NAME` is the unchanged experiment).
pub fn parse_variant(spec: &str) -> Result<Variant> {
    let bad = |m: &str| Error::Usage(format!("--variant {spec}: {m}"));
    let (name, sets) = match spec.split_once(':') {
        Some((n, s)) => (n.trim(), s.trim()),
        None => (spec.trim(), ""),
    };
    let set = if sets.is_empty() {
        Vec::new()
    } else {
        split_sets(sets).into_iter().map(str::to_string).collect()
    };
    let v = Variant {
        name: name.to_string(),
        set,
    };
    check_variant(&v).map_err(|m| bad(&m))?;
    Ok(v)
}

/// Splits `a=1,b=[1, 2],c=3` at the commas outside brackets and quotes.
fn split_sets(s: &str) -> Vec<&str> {
    let (mut depth, mut quoted, mut start) = (0i32, false, 0usize);
    let mut out = Vec::new();
    for (i, ch) in s.char_indices() {
        match ch {
            '"' => quoted = !quoted,
            '[' | '{' if !quoted => depth += 1,
            ']' | '}' if !quoted => depth -= 1,
            ',' if !quoted && depth == 0 => {
                out.push(s[start..i].trim());
                start = i + 1;
            }
            _ => {}
        }
    }
    out.push(s[start..].trim());
    out.into_iter().filter(|x| !x.is_empty()).collect()
}

fn check_variant(v: &Variant) -> std::result::Result<(), String> {
    if v.name.is_empty()
        || !v
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        return Err(format!(
            "variant name `{}` must be non-empty letters, digits, _ or -",
            v.name
        ));
    }
    for s in &v.set {
        let key = s
            .split_once('=')
            .map(|(k, _)| k.trim())
            .ok_or_else(|| format!("`{s}`: expected KEY=VALUE"))?;
        // Any field of the experiment may differ (the algorithm, the network, the
        // scenario …; loading checks the key); the name is the experiment's identity.
        if key == "name" {
            return Err(format!(
                "`{key}`: a variant changes fields of `{}`'s experiment, not its name",
                v.name
            ));
        }
    }
    Ok(())
}

/// A variants file (`experiments/variants/*.toml`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariantsFile {
    /// The experiment compared.
    pub experiment: String,
    /// What the comparison asks.
    pub description: String,
    /// Overrides applied to every variant (any field).
    #[serde(default)]
    pub set: BTreeMap<String, toml::Value>,
    /// The variants.
    pub variant: Vec<VariantEntry>,
}

/// One `[[variant]]` of a variants file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariantEntry {
    /// Variant name.
    pub name: String,
    /// Its overrides.
    #[serde(default)]
    pub set: BTreeMap<String, toml::Value>,
}

fn to_sets(m: &BTreeMap<String, toml::Value>) -> Vec<String> {
    m.iter().map(|(k, v)| format!("{k}={v}")).collect()
}

/// Reads a variants file: its experiment, its base overrides and its variants.
pub fn read_variants_file(path: &Path) -> Result<(String, Vec<String>, Vec<Variant>)> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let f: VariantsFile = toml::from_str(&text).map_err(|e| Error::Parse {
        origin: path.display().to_string(),
        message: e.to_string().trim().to_string(),
    })?;
    let variants = f
        .variant
        .iter()
        .map(|v| {
            let var = Variant {
                name: v.name.clone(),
                set: to_sets(&v.set),
            };
            check_variant(&var).map(|_| var).map_err(|m| Error::Parse {
                origin: path.display().to_string(),
                message: format!("variant `{}`: {m}", v.name),
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok((f.experiment, to_sets(&f.set), variants))
}

/// What to compare.
pub struct ComparePlan {
    /// Experiment name or file.
    pub experiment: String,
    /// Where experiment files are looked up.
    pub experiments_dir: PathBuf,
    /// Overrides for every variant.
    pub base_set: Vec<String>,
    /// The variants.
    pub variants: Vec<Variant>,
    /// Seeds per variant (ascending, distinct).
    pub seeds: Vec<u64>,
    /// Training steps per run (overrides `run.total_timesteps`).
    pub steps: Option<u64>,
    /// Output folder.
    pub out: PathBuf,
    /// No progress output.
    pub quiet: bool,
    /// One configuration over seeds (`run --seeds`): a single variant whose runs are
    /// `<out>/seed<k>/` (logs `<out>/seed<k>.log`) instead of `<out>/<variant>/seed<k>/`.
    pub flat: bool,
}

/// Validates every variant (loads the experiment with its overrides) before any training.
pub fn validate(plan: &ComparePlan) -> Result<()> {
    if plan.variants.is_empty() {
        return Err(Error::Usage(
            "compare needs at least one --variant (or --variants FILE)".into(),
        ));
    }
    if plan.seeds.is_empty() {
        return Err(Error::Usage("--seeds must be >= 1".into()));
    }
    if plan.flat && plan.variants.len() != 1 {
        return Err(Error::Runtime(
            "a multi-seed study holds exactly one configuration".into(),
        ));
    }
    let mut names = std::collections::HashSet::new();
    for v in &plan.variants {
        if !names.insert(v.name.clone()) {
            return Err(Error::Usage(format!(
                "variant name `{}` is used twice",
                v.name
            )));
        }
        let mut set = plan.base_set.clone();
        set.extend(v.set.iter().cloned());
        if let Some(n) = plan.steps {
            set.push(format!("run.total_timesteps={n}"));
        }
        experiment::load(&plan.experiment, &plan.experiments_dir, &set).map_err(|e| match e {
            Error::Override { spec, message } => Error::Override {
                spec: format!("{spec} (variant `{}`)", v.name),
                message,
            },
            other => other,
        })?;
    }
    Ok(())
}

/// Result of one run, read back from its directory.
pub struct RunResult {
    /// Variant name.
    pub variant: String,
    /// Seed.
    pub seed: u64,
    /// The protocol's summary.
    pub eval: Summary,
    /// The training log.
    pub log: Vec<LogRow>,
    /// Seconds of training.
    pub wall_time_s: f64,
}

impl RunResult {
    fn read(variant: &str, seed: u64, dir: &RunDir) -> Result<Self> {
        Ok(RunResult {
            variant: variant.to_string(),
            seed,
            eval: dir.read_eval()?,
            log: dir.read_log()?,
            wall_time_s: dir.read_summary()?.wall_time_s,
        })
    }
}

/// What [`compare`] did and produced.
pub struct Outcome {
    /// Every run's result, variants in plan order, seeds ascending (empty while runs are
    /// still queued on a scheduler).
    pub results: Vec<RunResult>,
    /// Runs this invocation trained, resumed or handed to a scheduler; the others were
    /// complete already.
    pub trained: usize,
    /// The `comparison.md` text (empty while runs are still queued).
    pub markdown: String,
    /// Set when runs were submitted to a scheduler and are not finished yet: what was
    /// submitted and how to collect the results.
    pub pending: Option<String>,
}

/// The folder of a variant's runs and logs.
fn variant_dir(plan: &ComparePlan, variant: &Variant) -> PathBuf {
    if plan.flat {
        plan.out.clone()
    } else {
        plan.out.join(&variant.name)
    }
}

/// The run directory of `variant` × `seed` under the plan's output folder.
pub fn run_dir(plan: &ComparePlan, variant: &Variant, seed: u64) -> RunDir {
    RunDir::at(variant_dir(plan, variant).join(format!("seed{seed}")))
}

/// The `workbench run … --continue` job of one variant × seed: whoever runs it, it trains
/// the run, resumes it from its checkpoint, or leaves it as it is when complete.
fn job(plan: &ComparePlan, v: &Variant, seed: u64, threads: usize) -> Result<Job> {
    let dir = run_dir(plan, v, seed);
    let mut args: Vec<String> = vec![
        "--experiments-dir".into(),
        plan.experiments_dir.display().to_string(),
        "-q".into(),
        "run".into(),
        plan.experiment.clone(),
        "--seed".into(),
        seed.to_string(),
        "--out".into(),
        dir.path().display().to_string(),
        "--continue".into(),
    ];
    let mut sets: Vec<String> = plan.base_set.iter().chain(&v.set).cloned().collect();
    // Each training gets its share of the cores for its update (results do not depend
    // on it), unless the plan sets it.
    if !sets.iter().any(|s| {
        ["ppo.threads", "run.threads"]
            .iter()
            .any(|k| s.trim_start().starts_with(k))
    }) {
        sets.push(format!("run.threads={threads}"));
    }
    for s in sets {
        args.extend(["--set".into(), s]);
    }
    if let Some(n) = plan.steps {
        args.extend(["--steps".into(), n.to_string()]);
    }
    let mut set = plan.base_set.clone();
    set.extend(v.set.iter().cloned());
    if let Some(n) = plan.steps {
        set.push(format!("run.total_timesteps={n}"));
    }
    let steps = crate::app::budget::apply(experiment::load(
        &plan.experiment,
        &plan.experiments_dir,
        &set,
    )?)?
    .0
    .run
    .total_timesteps;
    prepare_dir(&variant_dir(plan, v))?;
    Ok(Job {
        label: if plan.flat {
            format!("seed {seed}")
        } else {
            format!("{} seed {seed}", v.name)
        },
        log: variant_dir(plan, v).join(format!("seed{seed}.log")),
        dir,
        args,
        steps,
    })
}

/// The jobs of the runs that are not complete yet.
fn pending_jobs(plan: &ComparePlan, threads: usize) -> Result<Vec<Job>> {
    let mut jobs = Vec::new();
    for v in &plan.variants {
        for &seed in &plan.seeds {
            if !run_dir(plan, v, seed).is_completed() {
                jobs.push(job(plan, v, seed, threads)?);
            }
        }
    }
    Ok(jobs)
}

/// What [`compare`] would do with `runner`, as text (`--dry-run`): nothing is trained,
/// submitted or written.
pub fn dry_run(plan: &ComparePlan, runner: &dyn Runner, threads: usize) -> Result<String> {
    validate(plan)?;
    let jobs = pending_jobs(plan, threads)?;
    let complete = plan.variants.len() * plan.seeds.len() - jobs.len();
    Ok(format!(
        "{} runs, {complete} complete already; {} to train\n{}",
        plan.variants.len() * plan.seeds.len(),
        jobs.len(),
        runner.plan(&jobs)?
    ))
}

/// Runs every run that is not complete with `runner` (each job's `--continue` resumes an
/// unfinished one), then writes the comparison outputs; `threads` is each training's
/// `run.threads` unless the plan sets it.
pub fn compare(plan: &ComparePlan, runner: &dyn Runner, threads: usize) -> Result<Outcome> {
    validate(plan)?;
    prepare_dir(&plan.out)?;
    let _lock = crate::app::output::FolderLock::acquire(&plan.out)?;
    let jobs = pending_jobs(plan, threads)?;
    let trained = jobs.len();
    if let JobsOutcome::Submitted(message) = runner.run(jobs)? {
        return Ok(Outcome {
            results: Vec::new(),
            trained,
            markdown: String::new(),
            pending: Some(message),
        });
    }

    let mut results = Vec::new();
    for v in &plan.variants {
        for &seed in &plan.seeds {
            results.push(RunResult::read(&v.name, seed, &run_dir(plan, v, seed))?);
        }
    }
    let markdown = write_outputs(plan, &results)?;
    Ok(Outcome {
        results,
        trained,
        markdown,
        pending: None,
    })
}

/// Writes the table (Markdown and CSV), the plots and the recording; returns the Markdown.
fn write_outputs(plan: &ComparePlan, results: &[RunResult]) -> Result<String> {
    let rows = table(results, &plan.variants);
    let episodes = results.first().map(|r| r.eval.episodes).unwrap_or(0);
    let md = table::markdown(plan, episodes, &rows);
    atomic_write(&plan.out.join("comparison.md"), md.as_bytes())?;
    atomic_write(
        &plan.out.join("comparison.csv"),
        table::csv(&rows).as_bytes(),
    )?;
    figures::reward_curves(&plan.out.join("reward_curves.png"), plan, results)?;
    figures::scores(&plan.out.join("success_min_separation.png"), plan, results)?;
    recording::record(&plan.out.join("comparison.rrd"), plan, results)?;
    Ok(md)
}
