//! `workbench results`: the results tables (the book's results page, the README's summary),
//! regenerated from shipped runs — every seed's final and validation-chosen policy scored by
//! the test protocol, statistics over seeds, the steps and training time to the paper's level
//! (from `--test-curve` logs), and the baselines flown now on the same protocol.

use std::path::Path;
use std::sync::Arc;

use crate::agents::{AlgorithmKind, BASELINES};
use crate::app::eval_log::EvalRow;
use crate::app::run_dir::{RunDir, RunSummary, shipped_runs, shipped_runs_of};
use crate::error::Result;
use crate::experiment::Experiment;
use crate::protocol::mean_sd;
use crate::protocol::summary::{MIN_SEPARATION, PATH_RATIO, TIME_TO_GOAL};
use crate::protocol::{self, Summary};

/// One shipped seed run, as the table needs it.
pub struct SeedResult {
    /// Training seed.
    pub seed: u64,
    /// The test protocol's summary of the final policy.
    pub last: Summary,
    /// The test protocol's summary of `best.ckpt` and the step it was taken at.
    pub best: Option<(u64, Summary)>,
    /// The run summary.
    pub run: RunSummary,
    /// When the test curve first met the paper's count.
    pub to_paper: ToPaper,
    /// Seconds the run spent on test-curve evaluations (excluded from its wall time).
    pub test_time_s: f64,
}

/// When a run's test curve first met the paper's count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ToPaper {
    /// The run logged no test curve (trained without `--test-curve`), or the experiment
    /// has no paper count.
    NoCurve,
    /// No evaluation point met it.
    NotReached,
    /// The first evaluation point at the paper's count.
    At {
        /// Environment steps trained then.
        step: u64,
        /// The run's own seconds then: wall clock minus the test-curve runs so far
        /// (`None` for logs without `test_time_s`).
        training_s: Option<f64>,
    },
}

/// The first row of a test curve at `paper` successes or more, with the run's own time then.
pub fn time_to_paper(evals: &[EvalRow], paper: usize) -> ToPaper {
    if evals.iter().all(|r| r.test_successes.is_none()) {
        return ToPaper::NoCurve;
    }
    let mut test_s = Some(0.0);
    for r in evals {
        test_s = match (test_s, r.test_time_s) {
            (Some(a), Some(b)) => Some(a + b),
            _ => None,
        };
        if r.test_successes.is_some_and(|k| k >= paper) {
            return ToPaper::At {
                step: r.step,
                training_s: test_s.map(|t| r.wall_time_s - t),
            };
        }
    }
    ToPaper::NotReached
}

/// Reads one shipped run.
pub fn read_seed(dir: &RunDir, paper: Option<usize>) -> Result<SeedResult> {
    let run = dir.read_summary()?;
    let evals = dir.read_eval_log()?;
    let best = match (run.best_step, dir.read_eval_best()?) {
        (Some(step), Some(s)) => Some((step, s)),
        _ => None,
    };
    Ok(SeedResult {
        seed: run.seed,
        last: dir.read_eval()?,
        best,
        to_paper: match paper {
            Some(k) => time_to_paper(&evals, k),
            None => ToPaper::NoCurve,
        },
        test_time_s: evals.iter().filter_map(|r| r.test_time_s).sum(),
        run,
    })
}

fn successes(s: &Summary) -> String {
    let [lo, hi] = s.interval();
    format!("{} / {} [{lo:.3}, {hi:.3}]", s.successes, s.episodes)
}

fn min_sep(s: &Summary) -> String {
    s.spread(MIN_SEPARATION)
        .map(|m| format!("{:.0} / {:.0}", m.min, m.p5))
        .unwrap_or_else(|| "–".into())
}

fn mean_of(s: &Summary, key: &str, digits: usize) -> String {
    s.spread(key)
        .map(|m| format!("{:.digits$}", m.mean))
        .unwrap_or_else(|| "n/a".into())
}

/// Heading change per step, mean and p95 — and the speed change where the case commands it.
fn smoothness(s: &Summary, speed_control: bool) -> String {
    s.smoothness.map_or("n/a".into(), |m| {
        let turn = format!("{:.2}°, {:.2}°", m.turn_deg.mean, m.turn_deg.p95);
        if speed_control {
            format!(
                "{turn}; Δv {:.2}, {:.2} m/s",
                m.speed_change_mps.mean, m.speed_change_mps.p95
            )
        } else {
            turn
        }
    })
}

fn millions(steps: u64) -> String {
    format!("{:.1} M", steps as f64 / 1e6)
}

fn over_seeds(counts: &[usize], paper: Option<usize>) -> String {
    let xs: Vec<f64> = counts.iter().map(|&k| k as f64).collect();
    let (m, sd) = mean_sd(&xs);
    let lo = counts.iter().min().copied().unwrap_or(0);
    let hi = counts.iter().max().copied().unwrap_or(0);
    let at = paper
        .map(|p| {
            format!(
                "; {} / {} at the paper's level",
                counts.iter().filter(|&&k| k >= p).count(),
                counts.len()
            )
        })
        .unwrap_or_default();
    format!("{m:.1} ± {sd:.1} ({lo}–{hi}){at}")
}

/// Where [`update`] puts the full table in a Markdown file (the book's results page):
/// between these two lines.
pub const MARKERS: [&str; 2] = [
    "<!-- results: generated by `workbench results`; edits between the markers are overwritten -->",
    "<!-- end of results -->",
];

/// Where [`update`] puts the summary table (the README's): between these two lines.
pub const SUMMARY_MARKERS: [&str; 2] = [
    "<!-- results summary: generated by `workbench results`; edits between the markers are overwritten -->",
    "<!-- end of results summary -->",
];

/// Where [`update`] puts the algorithm study's table (the results page's): between these
/// two lines.
pub const ALGORITHM_MARKERS: [&str; 2] = [
    "<!-- algorithms: generated by `workbench results`; edits between the markers are overwritten -->",
    "<!-- end of algorithms -->",
];

/// The files `workbench results --update` rewrites with the paper cases' tables when it
/// names none.
pub const DEFAULT_FILES: [&str; 2] = ["docs/src/results.md", "README.md"];

/// The robust policies' results page, which `workbench results --update` also rewrites
/// when it names no file, with the tables of [`ROBUST_EXPERIMENTS`].
pub const ROBUST_PAGE: &str = "docs/src/results-robust.md";

/// The shipped experiments trained on randomised scenarios (`experiments/<name>.toml`).
pub const ROBUST_EXPERIMENTS: [&str; 2] = [
    "moving_stochastic_robust",
    "static_circle_noisy_position_robust",
];

/// The multi-agent results page, which `workbench results --update` also rewrites when it
/// names no file, with the table of [`MULTI_EXPERIMENTS`].
pub const MULTI_PAGE: &str = "docs/src/results-multi.md";

/// The multi-agent scenarios of the results page and, for each, the experiment whose
/// shipped runs fly it: its own, or (mixed traffic) the scenario its policies were trained on.
pub const MULTI_EXPERIMENTS: [(&str, &str); 4] = [
    ("multi_circle_8", "multi_circle_8"),
    ("multi_circle_8_mixed", "multi_circle_8"),
    ("multi_crossing_4", "multi_crossing_4"),
    ("multi_moving_mixed", "multi_moving_mixed"),
];

/// Where [`update`] puts the multi-agent table: between these two lines.
pub const MULTI_MARKERS: [&str; 2] = [
    "<!-- multi-agent results: generated by `workbench results`; edits between the markers are overwritten -->",
    "<!-- end of multi-agent results -->",
];

/// Every table.
pub struct Tables {
    /// Every seed, final and best-validation policy, the baselines: the results page's.
    pub full: String,
    /// One row per experiment: the README's.
    pub summary: String,
    /// The algorithm study: every algorithm's shipped seeds of each experiment that has
    /// runs of more than PPO (the results page's).
    pub algorithms: String,
    /// The multi-agent scenarios among the experiments: every shipped seed's final policy
    /// and the baselines on each ([`multi_table`]; empty without such scenarios).
    pub multi: String,
}

fn replace(text: &str, markers: [&str; 2], table: &str) -> Option<String> {
    let a = text.find(markers[0])? + markers[0].len();
    let b = a + text[a..].find(markers[1])?;
    Some(format!("{}\n{table}{}", &text[..a], &text[b..]))
}

/// `text` with the part between [`MARKERS`] replaced by `tables.full`, the part between
/// [`SUMMARY_MARKERS`] by `tables.summary` and the part between [`ALGORITHM_MARKERS`] by
/// `tables.algorithms`, wherever they are; `None` when no pair is there.
pub fn update(text: &str, tables: &Tables) -> Option<String> {
    let mut out: Option<String> = None;
    for (markers, table) in [
        (MARKERS, &tables.full),
        (SUMMARY_MARKERS, &tables.summary),
        (ALGORITHM_MARKERS, &tables.algorithms),
        (MULTI_MARKERS, &tables.multi),
    ] {
        if let Some(next) = replace(out.as_deref().unwrap_or(text), markers, table) {
            out = Some(next);
        }
    }
    out
}

/// The share of iterations whose `episode_cost` is within `limit`, over the whole log and
/// over its last tenth: "all / last 10 %" (iterations without a finished episode left out).
fn within_limit(log: &[crate::agents::log::LogRow], limit: f64) -> String {
    let share = |rows: &[crate::agents::log::LogRow]| {
        let costs: Vec<f64> = rows
            .iter()
            .map(|r| r.get("episode_cost"))
            .filter(|c| c.is_finite())
            .collect();
        if costs.is_empty() {
            return "–".to_string();
        }
        let k = costs.iter().filter(|&&c| c <= limit).count();
        format!("{:.0} %", 100.0 * k as f64 / costs.len() as f64)
    };
    let tail = &log[log.len() - log.len().div_ceil(10)..];
    format!("{} / {}", share(log), share(tail))
}

/// The algorithm study's table: for each experiment of `exps` with shipped runs of another
/// algorithm than PPO, every algorithm's seeds (registry order) and their statistics.
fn algorithm_table(exps: &[Arc<Experiment>], root: &Path) -> Result<String> {
    let mut table = crate::app::table::Markdown::new(&[
        "experiment",
        "algorithm",
        "seed",
        "final policy: successes [Wilson 95 %]",
        "best-validation policy: successes (step)",
        "paper's level first met: steps / training s",
        "conflict steps in training",
        "episode cost within the limit: all / last 10 % of iterations",
        "steps",
        "training s",
    ]);
    let mut any = false;
    // (A multi-agent scenario's algorithms are compared on its own page, [`multi_table`].)
    for exp in exps.iter().filter(|e| !e.scenario.is_multi()) {
        let name = &exp.scenario.name;
        let kinds: Vec<_> = crate::agents::ALGORITHMS
            .iter()
            .filter(|a| !shipped_runs_of(root, name, a.kind).is_empty())
            .collect();
        if kinds
            .iter()
            .all(|a| a.kind == crate::agents::AlgorithmKind::Ppo)
        {
            continue;
        }
        any = true;
        let n = exp.scenario.protocol_episodes();
        let paper = exp
            .scenario
            .evaluation
            .paper_successes
            .map(|k| k as usize)
            .filter(|&k| k <= n);
        let mut first = true;
        for a in kinds {
            let dirs = shipped_runs_of(root, name, a.kind);
            let mut last = Vec::new();
            let mut best = Vec::new();
            let mut conflicts = Vec::new();
            for (i, d) in dirs.iter().enumerate() {
                let s = read_seed(d, paper)?;
                let stored = d.read_experiment()?;
                let log = d.read_log()?;
                let cost = match stored.algorithm.ppo_schedule().1 {
                    Some(lag) => within_limit(&log, lag.cost_limit),
                    None => String::new(),
                };
                let c = s.run.final_log.as_ref().map(|r| r.core.conflict_steps);
                if let Some(c) = c.filter(|c| c.is_finite()) {
                    conflicts.push(c);
                }
                last.push(s.last.successes);
                if let Some((_, b)) = &s.best {
                    best.push(b.successes);
                }
                let to_paper = match s.to_paper {
                    ToPaper::At { step, training_s } => format!(
                        "{} / {}",
                        millions(step),
                        training_s.map_or("–".into(), |t| format!("{t:.0}"))
                    ),
                    ToPaper::NotReached => "not reached".into(),
                    ToPaper::NoCurve => "(no test curve)".into(),
                };
                table.row(vec![
                    if first { name.clone() } else { String::new() },
                    if i == 0 {
                        format!("`{}`", a.name)
                    } else {
                        String::new()
                    },
                    s.seed.to_string(),
                    successes(&s.last),
                    s.best.as_ref().map_or("–".into(), |(step, b)| {
                        format!("{} ({})", successes(b), millions(*step))
                    }),
                    to_paper,
                    c.filter(|c| c.is_finite())
                        .map_or("–".into(), |c| format!("{c:.0}")),
                    cost,
                    millions(s.run.steps),
                    format!("{:.0}", s.run.wall_time_s - s.test_time_s),
                ]);
                first = false;
            }
            if !dirs.is_empty() {
                let (m, sd) = mean_sd(&conflicts);
                table.row(vec![
                    String::new(),
                    String::new(),
                    format!("**{} seeds**", dirs.len()),
                    over_seeds(&last, paper),
                    if best.is_empty() {
                        "–".into()
                    } else {
                        over_seeds(&best, paper)
                    },
                    String::new(),
                    if conflicts.len() == dirs.len() {
                        format!("{m:.0} ± {sd:.0}")
                    } else {
                        "–".into()
                    },
                ]);
            }
        }
    }
    Ok(if any {
        table.render()
    } else {
        "No algorithm study is shipped.\n".into()
    })
}

/// The Markdown tables for the experiments `exps`, from the runs under `root`
/// (`<root>/<experiment>/seed<k>/`), with every baseline flown now.
pub fn markdown(exps: &[Arc<Experiment>], root: &Path) -> Result<Tables> {
    let mut summary_header = vec![
        "experiment".to_string(),
        "paper".into(),
        "PPO, final policy per seed".into(),
        "PPO, best-validation policy per seed".into(),
    ];
    summary_header.extend(BASELINES.iter().map(|b| format!("`{}`", b.name)));
    let summary_header: Vec<&str> = summary_header.iter().map(String::as_str).collect();
    let mut summary = crate::app::table::Markdown::new(&summary_header);
    let mut table = crate::app::table::Markdown::new(&[
        "experiment",
        "paper",
        "seed",
        "final policy: successes [Wilson 95 %]",
        "best-validation policy: successes (step)",
        "conflict episodes",
        "min separation min / p5 (m)",
        "path / straight",
        "time to goal (s)",
        "turn / step: mean, p95",
        "paper's level first met: steps / training s",
        "steps",
        "training s",
    ]);
    for exp in exps {
        let n = exp.scenario.protocol_episodes();
        let speed_control = exp.scenario.dynamics.speed_control;
        let paper = exp
            .scenario
            .evaluation
            .paper_successes
            .map(|k| k as usize)
            .filter(|&k| k <= n);
        let seeds = shipped_runs(root, &exp.scenario.name)
            .iter()
            .map(|d| read_seed(d, paper))
            .collect::<Result<Vec<_>>>()?;
        let counts = |f: &dyn Fn(&SeedResult) -> Option<usize>| {
            let c: Vec<String> = seeds.iter().filter_map(f).map(|k| k.to_string()).collect();
            if c.is_empty() {
                "–".into()
            } else {
                c.join(", ")
            }
        };
        let mut summary_row = vec![
            exp.scenario.name.clone(),
            paper.map_or("–".into(), |k| format!("{k} / {n}")),
            counts(&|s| Some(s.last.successes)),
            counts(&|s| s.best.as_ref().map(|b| b.1.successes)),
        ];
        // The experiment and the paper's count head its first row only.
        let mut first = true;
        let mut row = |cells: Vec<String>| {
            let head = if first {
                vec![
                    exp.scenario.name.clone(),
                    paper.map_or("–".into(), |k| format!("{k} / {n}")),
                ]
            } else {
                vec![String::new(), String::new()]
            };
            first = false;
            table.row(head.into_iter().chain(cells).collect());
        };
        for s in &seeds {
            let to_paper = match s.to_paper {
                ToPaper::At { step, training_s } => format!(
                    "{} / {}",
                    millions(step),
                    training_s.map_or("–".into(), |t| format!("{t:.0}"))
                ),
                ToPaper::NotReached => "not reached".into(),
                ToPaper::NoCurve => "(no test curve)".into(),
            };
            let best = s.best.as_ref().map_or("–".into(), |(step, b)| {
                format!("{} ({})", successes(b), millions(*step))
            });
            let l = &s.last;
            row(vec![
                s.seed.to_string(),
                successes(l),
                best,
                l.conflict_episodes.to_string(),
                min_sep(l),
                mean_of(l, PATH_RATIO, 3),
                mean_of(l, TIME_TO_GOAL, 1),
                smoothness(l, speed_control),
                to_paper,
                millions(s.run.steps),
                format!("{:.0}", s.run.wall_time_s - s.test_time_s),
            ]);
        }
        if !seeds.is_empty() {
            let last: Vec<usize> = seeds.iter().map(|s| s.last.successes).collect();
            let best: Vec<usize> = seeds
                .iter()
                .filter_map(|s| s.best.as_ref().map(|b| b.1.successes))
                .collect();
            row(vec![
                format!("**{} seeds**", seeds.len()),
                over_seeds(&last, paper),
                if best.is_empty() {
                    "–".into()
                } else {
                    over_seeds(&best, paper)
                },
            ]);
        }
        for b in BASELINES {
            let (s, _) = protocol::evaluate(exp, (b.make)(&exp.scenario, &exp.baselines).as_mut());
            summary_row.push(s.successes.to_string());
            row(vec![
                format!("`{}`", b.name),
                successes(&s),
                String::new(),
                s.conflict_episodes.to_string(),
                min_sep(&s),
                mean_of(&s, PATH_RATIO, 3),
                mean_of(&s, TIME_TO_GOAL, 1),
                smoothness(&s, speed_control),
            ]);
        }
        summary.row(summary_row);
    }
    Ok(Tables {
        full: table.render(),
        summary: summary.render(),
        algorithms: algorithm_table(exps, root)?,
        multi: multi_table(exps, root)?,
    })
}

/// The experiment whose shipped runs fly multi-agent scenario `name` ([`MULTI_EXPERIMENTS`];
/// its own otherwise).
fn trained_on(name: &str) -> &str {
    MULTI_EXPERIMENTS
        .iter()
        .find(|(n, _)| *n == name)
        .map_or(name, |(_, from)| from)
}

/// The multi-agent table: for each multi-agent scenario of `exps`, every shipped seed's final
/// policy (of the experiment [`trained_on`] names) and every baseline, flown now on its test
/// protocol — all-agents successes, agent successes, conflict pairs, the closest pair, path
/// ratio and time to goal per agent, the worst agent's path ratio.
fn multi_table(exps: &[Arc<Experiment>], root: &Path) -> Result<String> {
    let mut table = crate::app::table::Markdown::new(&[
        "scenario",
        "policy",
        "seed",
        "all agents: successes [Wilson 95 %]",
        "agent successes",
        "conflict pairs",
        "closest pair: min / p5 (m)",
        "path / straight",
        "time to goal (s)",
        "worst agent's path / straight",
    ]);
    let mut any = false;
    for exp in exps.iter().filter(|e| e.scenario.is_multi()) {
        any = true;
        let name = exp.scenario.name.clone();
        let from = trained_on(&name);
        let mut first = true;
        let mut row = |policy: String, seed: String, s: &Summary| {
            let m = s.multi.as_ref().expect("a multi-agent protocol");
            let [lo, hi] = m.all_agents_success_interval;
            let head = if first { name.clone() } else { String::new() };
            first = false;
            vec![
                head,
                policy,
                seed,
                format!(
                    "{} / {} [{lo:.3}, {hi:.3}]",
                    m.all_agents_successes, m.episodes
                ),
                format!("{} / {}", s.successes, s.episodes),
                m.conflict_pairs.to_string(),
                m.min_pairwise_separation_m
                    .map_or("–".into(), |d| format!("{:.0} / {:.0}", d.min, d.p5)),
                mean_of(s, PATH_RATIO, 3),
                mean_of(s, TIME_TO_GOAL, 1),
                m.worst_path_ratio
                    .map_or("n/a".into(), |d| format!("{:.3}", d.mean)),
            ]
        };
        // The learned policies: shared-policy PPO's seeds, then MAPPO's where shipped.
        for (kind, what) in [
            (AlgorithmKind::Ppo, "shared PPO"),
            (AlgorithmKind::Mappo, "MAPPO"),
        ] {
            let mut all = Vec::new();
            for (i, d) in shipped_runs_of(root, from, kind).iter().enumerate() {
                let (mut policy, _, _) =
                    crate::agents::load_policy(&d.file(RunDir::CHECKPOINT), &exp.scenario)?;
                let (s, _) = protocol::evaluate(exp, policy.as_mut());
                all.push(s.multi.as_ref().map_or(0, |m| m.all_agents_successes));
                let label = if i > 0 {
                    String::new()
                } else if from == name {
                    what.into()
                } else {
                    format!("{what} of `{from}`")
                };
                let seed = d.read_summary()?.seed.to_string();
                table.row(row(label, seed, &s));
            }
            if !all.is_empty() {
                let xs: Vec<f64> = all.iter().map(|&k| k as f64).collect();
                let (m, sd) = mean_sd(&xs);
                table.row(vec![
                    String::new(),
                    String::new(),
                    format!("**{} seeds**", all.len()),
                    format!(
                        "{m:.1} ± {sd:.1} ({}–{})",
                        all.iter().min().unwrap_or(&0),
                        all.iter().max().unwrap_or(&0)
                    ),
                ]);
            }
        }
        for b in BASELINES {
            let (s, _) = protocol::evaluate(exp, (b.make)(&exp.scenario, &exp.baselines).as_mut());
            table.row(row(format!("`{}`", b.name), String::new(), &s));
        }
    }
    Ok(if any { table.render() } else { String::new() })
}
