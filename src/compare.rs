//! `workbench compare`: reward-coefficient (and PPO-schedule) variants × seeds, each an
//! ordinary run directory trained by its own `workbench run` process, scored with the
//! experiment's protocol — never with the training reward, which the variants change.
//!
//! Output folder:
//!
//! | path | what |
//! | --- | --- |
//! | `<variant>/seed<k>/` | the run directory of one variant and seed |
//! | `<variant>/seed<k>.log` | that process's output |
//! | `comparison.md`, `comparison.csv` | the table |
//! | `reward_curves.png` | episode reward mean per variant, mean and min–max band over seeds |
//! | `success_min_separation.png` | success rate per run, and the per-episode minimum separations |
//! | `comparison.rrd` | every variant's training curves, one blueprint |

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use plotters::prelude::*;
use serde::Deserialize;

use crate::error::{Error, Result};
use crate::evaluation::Summary;
use crate::experiment;
use crate::figures::canvas::{FONT, draw_err, save_png, text};
use crate::figures::curves::{PALETTE, band, reward_curves};
use crate::output::{atomic_write, prepare_dir};
use crate::ppo::log::{LogRow, from_csv};
use crate::run::{EVAL_FILE, LOG_FILE, RunSummary, SUMMARY_FILE, Status};

/// One variant: a name and `key=value` overrides of `reward.*` / `ppo.*` fields.
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    pub name: String,
    pub set: Vec<String>,
}

/// Only these sections may differ between variants: everything the protocol depends on
/// (world, dynamics, safety, evaluation) stays the same, so the comparison is fair.
pub const VARIABLE_SECTIONS: &[&str] = &["reward.", "ppo."];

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
        if !VARIABLE_SECTIONS.iter().any(|p| key.starts_with(p)) {
            return Err(format!(
                "`{key}`: variants may change only {} fields (the protocol must stay the same); use --set for all variants",
                VARIABLE_SECTIONS
                    .iter()
                    .map(|p| format!("{p}*"))
                    .collect::<Vec<_>>()
                    .join(" and ")
            ));
        }
    }
    Ok(())
}

/// A variants file (`experiments/variants/*.toml`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariantsFile {
    pub experiment: String,
    pub description: String,
    /// Overrides applied to every variant (any field).
    #[serde(default)]
    pub set: BTreeMap<String, toml::Value>,
    pub variant: Vec<VariantEntry>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariantEntry {
    pub name: String,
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
    pub experiment: String,
    pub experiments_dir: PathBuf,
    pub base_set: Vec<String>,
    pub variants: Vec<Variant>,
    pub seeds: u64,
    pub steps: Option<u64>,
    pub jobs: usize,
    pub out: PathBuf,
    pub quiet: bool,
}

/// Validates every variant (loads the experiment with its overrides) before any training.
pub fn validate(plan: &ComparePlan) -> Result<()> {
    if plan.variants.is_empty() {
        return Err(Error::Usage(
            "compare needs at least one --variant (or --variants FILE)".into(),
        ));
    }
    if plan.seeds == 0 || plan.jobs == 0 {
        return Err(Error::Usage("--seeds and --jobs must be >= 1".into()));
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
            set.push(format!("ppo.total_timesteps={n}"));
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

/// One variant × seed job.
struct Job {
    variant: usize,
    seed: u64,
    dir: PathBuf,
    log: PathBuf,
    args: Vec<String>,
}

/// The state of a run directory.
fn completed(dir: &Path) -> bool {
    std::fs::read_to_string(dir.join(SUMMARY_FILE))
        .ok()
        .and_then(|t| serde_json::from_str::<RunSummary>(&t).ok())
        .is_some_and(|s| s.status == Status::Completed)
        && dir.join(EVAL_FILE).is_file()
}

/// Result of one run, read back from its directory.
pub struct RunResult {
    pub variant: String,
    pub seed: u64,
    pub eval: Summary,
    pub log: Vec<LogRow>,
    pub wall_time_s: f64,
}

/// Runs (or skips / resumes) every job, then writes the comparison outputs.
pub fn compare(plan: &ComparePlan) -> Result<(Vec<RunResult>, usize)> {
    validate(plan)?;
    prepare_dir(&plan.out)?;
    let exe = std::env::current_exe()
        .map_err(|e| Error::Runtime(format!("locating the workbench binary: {e}")))?;
    let mut jobs = Vec::new();
    for (vi, v) in plan.variants.iter().enumerate() {
        for seed in 1..=plan.seeds {
            let dir = plan.out.join(&v.name).join(format!("seed{seed}"));
            let log = plan.out.join(&v.name).join(format!("seed{seed}.log"));
            if completed(&dir) {
                continue;
            }
            let exp_arg = plan.experiment.clone();
            let mut args: Vec<String> = vec![
                "--experiments-dir".into(),
                plan.experiments_dir.display().to_string(),
                "-q".into(),
                "run".into(),
                exp_arg,
            ];
            if dir.join(crate::ppo::policy::CHECKPOINT_FILE).is_file() {
                args.extend(["--resume".into(), dir.display().to_string()]);
            } else {
                if dir.exists() {
                    std::fs::remove_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
                }
                args.extend([
                    "--seed".into(),
                    seed.to_string(),
                    "--out".into(),
                    dir.display().to_string(),
                ]);
                for s in plan.base_set.iter().chain(&v.set) {
                    args.extend(["--set".into(), s.clone()]);
                }
            }
            if let Some(n) = plan.steps {
                args.extend(["--steps".into(), n.to_string()]);
            }
            prepare_dir(&plan.out.join(&v.name))?;
            jobs.push(Job {
                variant: vi,
                seed,
                dir,
                log,
                args,
            });
        }
    }
    let trained = jobs.len();
    run_jobs(&exe, jobs, plan)?;

    let mut results = Vec::new();
    for v in &plan.variants {
        for seed in 1..=plan.seeds {
            let dir = plan.out.join(&v.name).join(format!("seed{seed}"));
            results.push(read_result(&v.name, seed, &dir)?);
        }
    }
    write_outputs(plan, &results)?;
    Ok((results, trained))
}

fn run_jobs(exe: &Path, jobs: Vec<Job>, plan: &ComparePlan) -> Result<()> {
    let mut pending = jobs.into_iter();
    let mut running: Vec<(Job, std::process::Child)> = Vec::new();
    let mut failures = Vec::new();
    loop {
        while running.len() < plan.jobs {
            let Some(job) = pending.next() else { break };
            let log = std::fs::File::create(&job.log).map_err(|e| Error::io(&job.log, e))?;
            let err = log.try_clone().map_err(|e| Error::io(&job.log, e))?;
            if !plan.quiet {
                println!(
                    "training {} seed {} → {}",
                    plan.variants[job.variant].name,
                    job.seed,
                    job.dir.display()
                );
            }
            let child = Command::new(exe)
                .args(&job.args)
                .stdout(log)
                .stderr(err)
                .spawn()
                .map_err(|e| Error::Runtime(format!("starting {}: {e}", exe.display())))?;
            running.push((job, child));
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
        let mut k = 0;
        while k < running.len() {
            match running[k].1.try_wait() {
                Ok(Some(status)) => {
                    let (job, _) = running.swap_remove(k);
                    if !status.success() {
                        failures.push(format!(
                            "{} seed {} exited with {status} (see {})",
                            plan.variants[job.variant].name,
                            job.seed,
                            job.log.display()
                        ));
                    }
                }
                Ok(None) => k += 1,
                Err(e) => {
                    return Err(Error::Runtime(format!(
                        "waiting for a training process: {e}"
                    )));
                }
            }
        }
    }
    if failures.is_empty() {
        Ok(())
    } else {
        Err(Error::Runtime(format!(
            "training failed: {}",
            failures.join("; ")
        )))
    }
}

fn read_result(variant: &str, seed: u64, dir: &Path) -> Result<RunResult> {
    let read = |f: &str| {
        let p = dir.join(f);
        std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))
    };
    let eval: Summary = serde_json::from_str(&read(EVAL_FILE)?).map_err(|e| Error::Parse {
        origin: dir.join(EVAL_FILE).display().to_string(),
        message: e.to_string(),
    })?;
    let summary: RunSummary =
        serde_json::from_str(&read(SUMMARY_FILE)?).map_err(|e| Error::Parse {
            origin: dir.join(SUMMARY_FILE).display().to_string(),
            message: e.to_string(),
        })?;
    let log = from_csv(&read(LOG_FILE)?).map_err(|m| Error::Parse {
        origin: dir.join(LOG_FILE).display().to_string(),
        message: m,
    })?;
    Ok(RunResult {
        variant: variant.to_string(),
        seed,
        eval,
        log,
        wall_time_s: summary.wall_time_s,
    })
}

fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    let sd = if v.len() > 1 {
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (m, sd)
}

/// One table row per variant.
pub struct Row {
    pub variant: String,
    pub seeds: usize,
    pub success: (f64, f64),
    pub conflict_episodes: f64,
    pub min_sep_p5: f64,
    pub path_ratio: f64,
    pub time_to_goal_s: f64,
    pub wall_time_s: f64,
}

pub fn table(results: &[RunResult], variants: &[Variant]) -> Vec<Row> {
    variants
        .iter()
        .map(|v| {
            let rs: Vec<&RunResult> = results.iter().filter(|r| r.variant == v.name).collect();
            let f = |g: &dyn Fn(&RunResult) -> Option<f64>| {
                let xs: Vec<f64> = rs.iter().filter_map(|r| g(r)).collect();
                if xs.is_empty() {
                    f64::NAN
                } else {
                    mean_sd(&xs).0
                }
            };
            Row {
                variant: v.name.clone(),
                seeds: rs.len(),
                success: mean_sd(&rs.iter().map(|r| r.eval.success_rate).collect::<Vec<_>>()),
                conflict_episodes: f(&|r| Some(r.eval.conflict_episodes as f64)),
                min_sep_p5: f(&|r| r.eval.min_separation_m.map(|s| s.p5 as f64)),
                path_ratio: f(&|r| r.eval.path_ratio.map(|s| s.mean as f64)),
                time_to_goal_s: f(&|r| r.eval.time_to_goal_s.map(|s| s.mean as f64)),
                wall_time_s: f(&|r| Some(r.wall_time_s)),
            }
        })
        .collect()
}

fn write_outputs(plan: &ComparePlan, results: &[RunResult]) -> Result<()> {
    let rows = table(results, &plan.variants);
    let episodes = results.first().map(|r| r.eval.episodes).unwrap_or(0);
    let mut md = format!(
        "# {}: {} variants × {} seeds\n\nScores from the protocol ({} episodes, the same evaluation seeds for every run), never from the training reward.\n\n| variant | overrides | success (mean ± sd) | conflict episodes | min separation p5 (m) | path / straight | time to goal (s) | wall time per run (s) |\n| --- | --- | --- | --- | --- | --- | --- | --- |\n",
        plan.experiment,
        plan.variants.len(),
        plan.seeds,
        episodes
    );
    let mut csv = String::from(
        "variant,overrides,seeds,success_mean,success_sd,conflict_episodes,min_separation_p5_m,path_ratio,time_to_goal_s,wall_time_s\n",
    );
    for (r, v) in rows.iter().zip(&plan.variants) {
        // `;`-separated so that the CSV cell holds no comma.
        let over = if v.set.is_empty() {
            "(none)".to_string()
        } else {
            v.set.join("; ")
        };
        md.push_str(&format!(
            "| {} | `{}` | {:.3} ± {:.3} | {:.1} | {:.1} | {:.3} | {:.1} | {:.0} |\n",
            r.variant,
            over,
            r.success.0,
            r.success.1,
            r.conflict_episodes,
            r.min_sep_p5,
            r.path_ratio,
            r.time_to_goal_s,
            r.wall_time_s
        ));
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{}\n",
            r.variant,
            over.replace([',', '"'], " "),
            r.seeds,
            r.success.0,
            r.success.1,
            r.conflict_episodes,
            r.min_sep_p5,
            r.path_ratio,
            r.time_to_goal_s,
            r.wall_time_s
        ));
    }
    atomic_write(&plan.out.join("comparison.md"), md.as_bytes())?;
    atomic_write(&plan.out.join("comparison.csv"), csv.as_bytes())?;
    plot_curves(&plan.out.join("reward_curves.png"), plan, results)?;
    plot_scores(&plan.out.join("success_min_separation.png"), plan, results)?;
    record(&plan.out.join("comparison.rrd"), plan, results)
}

fn plot_curves(path: &Path, plan: &ComparePlan, results: &[RunResult]) -> Result<()> {
    let bands: Vec<(String, crate::figures::curves::Band)> = plan
        .variants
        .iter()
        .filter_map(|v| {
            let logs: Vec<Vec<LogRow>> = results
                .iter()
                .filter(|r| r.variant == v.name)
                .map(|r| r.log.clone())
                .collect();
            band(&logs).map(|b| (v.name.clone(), b))
        })
        .collect();
    let caption = format!(
        "{}: episode reward mean per variant, min–max over {} seeds (training rewards differ)",
        plan.experiment, plan.seeds
    );
    save_png(path, 1100, 650, |root| {
        reward_curves(root, &caption, &bands)
    })
}

/// A categorical strip chart: one column per variant name, y from 0 to `y_max`.
fn strip_chart<'a, 'b: 'a>(
    area: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    caption: &str,
    y_max: f64,
    y_desc: &str,
    names: &[String],
) -> std::result::Result<
    ChartContext<
        'a,
        BitMapBackend<'b>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    String,
> {
    let n = names.len() as f64;
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 18))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..n - 0.5, 0.0..y_max)
        .map_err(draw_err)?;
    let label = |x: &f64| {
        let k = x.round();
        if (x - k).abs() < 1e-6 && k >= 0.0 {
            names.get(k as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(names.len() * 2 + 1)
        .x_label_formatter(&label)
        .y_desc(y_desc)
        .label_style(text(14))
        .axis_desc_style(text(16))
        .draw()
        .map_err(draw_err)?;
    Ok(chart)
}

fn plot_scores(path: &Path, plan: &ComparePlan, results: &[RunResult]) -> Result<()> {
    let sep = results.first().map(|r| r.eval.separation_m).unwrap_or(0.0);
    save_png(path, 1300, 620, |root| {
        let (left, right) = root.split_horizontally(520);
        let n = plan.variants.len() as f64;
        let names: Vec<String> = plan.variants.iter().map(|v| v.name.clone()).collect();
        let mut chart = strip_chart(
            &left,
            "success rate per run (dots) and mean (bar)",
            1.05,
            "success rate (protocol)",
            &names,
        )?;
        for (k, v) in plan.variants.iter().enumerate() {
            let c = PALETTE[k % PALETTE.len()];
            let rs: Vec<f64> = results
                .iter()
                .filter(|r| r.variant == v.name)
                .map(|r| r.eval.success_rate)
                .collect();
            let m = mean_sd(&rs).0;
            let x = k as f64;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(x - 0.3, m), (x + 0.3, m)],
                    c.stroke_width(3),
                )))
                .map_err(draw_err)?;
            chart
                .draw_series(rs.iter().enumerate().map(|(j, s)| {
                    Circle::new(
                        (x - 0.15 + 0.3 * j as f64 / rs.len().max(1) as f64, *s),
                        5,
                        c.filled(),
                    )
                }))
                .map_err(draw_err)?;
        }
        let hi = results
            .iter()
            .flat_map(|r| r.eval.per_episode.iter().map(|m| m.min_separation_m as f64))
            .filter(|x| x.is_finite())
            .fold(sep.max(1.0), f64::max)
            * 1.05;
        let mut chart = strip_chart(
            &right,
            "per-episode minimum separation, all seeds",
            hi,
            "minimum separation (m)",
            &names,
        )?;
        for (k, v) in plan.variants.iter().enumerate() {
            let c = PALETTE[k % PALETTE.len()];
            let pts: Vec<f64> = results
                .iter()
                .filter(|r| r.variant == v.name)
                .flat_map(|r| r.eval.per_episode.iter().map(|m| m.min_separation_m as f64))
                .filter(|x| x.is_finite())
                .collect();
            chart
                .draw_series(pts.iter().enumerate().map(|(j, d)| {
                    // Deterministic jitter spreads the strip.
                    let jit = ((j * 2654435761usize) % 1000) as f64 / 1000.0 - 0.5;
                    Circle::new((k as f64 + 0.6 * jit, *d), 2, c.mix(0.5).filled())
                }))
                .map_err(draw_err)?;
        }
        if sep > 0.0 {
            let orange = RGBColor(255, 127, 14);
            chart
                .draw_series(LineSeries::new(
                    [(-0.5, sep), (n - 0.5, sep)],
                    orange.stroke_width(2),
                ))
                .map_err(draw_err)?
                .label(format!("separation {sep} m"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], orange.stroke_width(2))
                });
            chart
                .configure_series_labels()
                .label_font(text(14))
                .background_style(WHITE.mix(0.85))
                .draw()
                .map_err(draw_err)?;
        }
        Ok(())
    })
}

fn record(path: &Path, plan: &ComparePlan, results: &[RunResult]) -> Result<()> {
    use rerun::blueprint::{Blueprint, Grid, TimeSeriesView};
    let fail =
        |e: &dyn std::fmt::Display| Error::Runtime(format!("recording {}: {e}", path.display()));
    let metrics = [
        "episode_return_mean",
        "success_rate",
        "entropy",
        "approx_kl",
    ];
    let views: Vec<rerun::blueprint::ContainerLike> = metrics
        .iter()
        .map(|m| {
            TimeSeriesView::new(*m)
                .with_contents([format!("+ /compare/*/*/{m}")])
                .into()
        })
        .collect();
    let rec = rerun::RecordingStreamBuilder::new("uas_workbench_compare")
        .recording_name(format!("compare {}", plan.experiment))
        .with_blueprint(Blueprint::new(Grid::new(views)))
        .save(path)
        .map_err(|e| fail(&e))?;
    for (k, v) in plan.variants.iter().enumerate() {
        let c = PALETTE[k % PALETTE.len()];
        for r in results.iter().filter(|r| r.variant == v.name) {
            for m in metrics {
                rec.log_static(
                    format!("compare/{}/seed{}/{m}", v.name, r.seed),
                    &rerun::SeriesLines::new()
                        .with_names([format!("{} seed {}", v.name, r.seed)])
                        .with_colors([rerun::Color::from_rgb(c.0, c.1, c.2)]),
                )
                .map_err(|e| fail(&e))?;
            }
            for row in &r.log {
                rec.set_time_sequence("step", row.step as i64);
                let vals = [
                    row.episode_return_mean,
                    row.success_rate,
                    row.entropy,
                    row.approx_kl,
                ];
                for (m, val) in metrics.iter().zip(vals) {
                    if val.is_finite() {
                        rec.log(
                            format!("compare/{}/seed{}/{m}", v.name, r.seed),
                            &rerun::Scalars::single(val),
                        )
                        .map_err(|e| fail(&e))?;
                    }
                }
            }
        }
    }
    rec.flush_blocking().map_err(|e| fail(&e))?;
    rec.disconnect();
    Ok(())
}
