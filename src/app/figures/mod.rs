//! `workbench figures`: every figure of the paper as a PNG, the generic figures of any other
//! experiment, and one animated GIF of a test episode per experiment — all from real data:
//! the training logs of run directories and evaluations of their trained policies with the
//! experiments' protocols. Which figures exist is [`registry`]'s business; this module draws
//! them.

pub(crate) mod canvas;
pub(crate) mod curves;
pub mod frame;
pub(crate) mod gif;
pub(crate) mod map;
pub(crate) mod multi;
pub mod registry;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use plotters::prelude::*;

use crate::agents::AlgorithmKind;
use crate::agents::log::LogRow;
use crate::app::eval_log::EvalRow;
use crate::app::output::prepare_dir;
use crate::app::run_dir::RunDir;
use crate::error::{Error, Result};
use crate::experiment;
use crate::experiment::Experiment;
use crate::protocol::{self, Episode, EpisodeSpec, Summary};
use crate::sim::make_env;
use crate::sim::scenario::ActionMode;
use canvas::save_png;
use registry::{Figure, Kind};

/// Training logs and (optionally) a trained policy of one experiment: the runs of one
/// algorithm — PPO's where there are any (the paper's figures are PPO's), else the first
/// algorithm's found — and every algorithm's runs for the algorithm figure.
pub struct Case {
    /// The experiment, as stored in its first run directory of that algorithm.
    pub exp: Arc<Experiment>,
    /// One log per seed run of that algorithm.
    pub logs: Vec<(PathBuf, Vec<LogRow>)>,
    /// Checkpoint of the policy used for evaluation figures.
    pub policy: Option<PathBuf>,
    /// Every algorithm's runs of the experiment, in registry order.
    pub by_algorithm: Vec<(AlgorithmKind, Vec<StudyRun>)>,
}

/// One run of an algorithm study: its training log and its validation (and test-curve) log.
pub struct StudyRun {
    /// The run directory.
    pub dir: PathBuf,
    /// `train_log.csv`.
    pub log: Vec<LogRow>,
    /// `eval_log.csv`.
    pub evals: Vec<EvalRow>,
}

/// Collects the run directories under `roots` (see [`RunDir::find`]) and groups them by
/// experiment and algorithm.
pub fn discover(roots: &[PathBuf]) -> Result<BTreeMap<String, Case>> {
    let mut groups: BTreeMap<String, BTreeMap<AlgorithmKind, Vec<(RunDir, Experiment)>>> =
        BTreeMap::new();
    for d in RunDir::find(roots)? {
        let exp = d.read_experiment()?;
        groups
            .entry(exp.scenario.name.clone())
            .or_default()
            .entry(exp.kind())
            .or_default()
            .push((d, exp));
    }
    let mut cases = BTreeMap::new();
    for (name, mut by_kind) in groups {
        let mut by_algorithm = Vec::new();
        for a in crate::agents::ALGORITHMS {
            if let Some(runs) = by_kind.get(&a.kind) {
                let study = runs
                    .iter()
                    .map(|(d, _)| {
                        Ok(StudyRun {
                            dir: d.path().to_path_buf(),
                            log: d.read_log()?,
                            evals: d.read_eval_log()?,
                        })
                    })
                    .collect::<Result<Vec<_>>>()?;
                by_algorithm.push((a.kind, study));
            }
        }
        let main = if by_kind.contains_key(&AlgorithmKind::Ppo) {
            AlgorithmKind::Ppo
        } else {
            by_algorithm[0].0
        };
        let runs = by_kind.remove(&main).expect("the chosen algorithm's runs");
        let mut case: Option<Case> = None;
        for (d, exp) in runs {
            let log = d.read_log()?;
            let c = case.get_or_insert_with(|| Case {
                exp: Arc::new(exp),
                logs: Vec::new(),
                policy: None,
                by_algorithm: Vec::new(),
            });
            c.logs.push((d.path().to_path_buf(), log));
            if c.policy.is_none() && d.has_checkpoint() {
                c.policy = Some(d.checkpoint());
            }
        }
        let mut case = case.expect("a group has runs");
        case.by_algorithm = by_algorithm;
        cases.insert(name, case);
    }
    Ok(cases)
}

/// What `generate` produced.
#[derive(Debug, Default)]
pub struct Report {
    /// Files written.
    pub written: Vec<PathBuf>,
    /// (figure, reason) for figures that need data that was not given.
    pub skipped: Vec<(String, String)>,
}

struct Evaluated {
    summary: Summary,
    episodes: Vec<Episode>,
    /// The protocol's first scenario flown with the mean action (demo and animation).
    demo: Episode,
    /// A multi-agent scenario's first test episode, every aircraft.
    multi_demo: Option<protocol::multi::MultiEpisode>,
}

fn evaluate_policy(exp: &Arc<Experiment>, ckpt: &Path) -> Result<Evaluated> {
    let (mut policy, _, _) = crate::agents::load_policy(ckpt, &exp.scenario)?;
    let (summary, episodes) = protocol::evaluate(exp, policy.as_mut());
    let spec: EpisodeSpec = protocol::episodes(&exp.scenario)[0];
    if exp.scenario.is_multi() {
        let mut env = crate::sim::MultiEnv::new(exp.scenario.clone(), 0);
        let mut pilots = crate::agents::aircraft_pilots(&exp.scenario, &exp.baselines);
        let multi_demo = protocol::multi::run_multi_episode(
            &mut env,
            policy.as_mut(),
            &mut pilots,
            &spec,
            ActionMode::Mean,
        );
        let demo = multi_demo.agents[0].clone();
        return Ok(Evaluated {
            summary,
            episodes,
            demo,
            multi_demo: Some(multi_demo),
        });
    }
    let mut env = make_env(&exp.scenario, 0);
    let demo = protocol::run_episode(&mut env, policy.as_mut(), &spec, ActionMode::Mean);
    Ok(Evaluated {
        summary,
        episodes,
        demo,
        multi_demo: None,
    })
}

/// Generates the figures of `only` (or of every experiment: the paper's cases and every
/// experiment among `cases`) into `out`. Experiments without runs come from
/// `experiments_dir` or the built-in cases.
pub fn generate(
    cases: &BTreeMap<String, Case>,
    experiments_dir: &Path,
    only: Option<&str>,
    out: &Path,
) -> Result<Report> {
    let names: Vec<String> = match only {
        Some(n) => vec![n.to_string()],
        None => {
            let mut names: Vec<String> = registry::paper_experiments()
                .into_iter()
                .map(str::to_string)
                .collect();
            names.extend(
                cases
                    .keys()
                    .filter(|k| !names.contains(k))
                    .cloned()
                    .collect::<Vec<_>>(),
            );
            names
        }
    };
    // Every experiment resolves before anything is drawn.
    let exps = names
        .iter()
        .map(|n| match cases.get(n) {
            Some(c) => Ok(c.exp.clone()),
            None => experiment::load(n, experiments_dir, &[]).map(Arc::new),
        })
        .collect::<Result<Vec<_>>>()?;
    prepare_dir(out)?;
    let mut report = Report::default();
    for exp in &exps {
        let case = cases.get(&exp.scenario.name);
        let evaluated = match case.and_then(|c| c.policy.as_ref()) {
            Some(ckpt) => Some(evaluate_policy(exp, ckpt)?),
            None => None,
        };
        let studied = case.map_or(0, |c| c.by_algorithm.len());
        for fig in registry::figures_of(exp, studied) {
            let path = out.join(format!("{}.{}", fig.stem, fig.kind.extension()));
            let ctx = Context {
                exp,
                case,
                ev: evaluated.as_ref(),
                experiments_dir,
            };
            match draw(&fig, &ctx, &path)? {
                Ok(()) => report.written.push(path),
                Err(why) => report.skipped.push((fig.stem.clone(), why)),
            }
        }
    }
    Ok(report)
}

/// What a drawer may use.
struct Context<'a> {
    exp: &'a Arc<Experiment>,
    case: Option<&'a Case>,
    ev: Option<&'a Evaluated>,
    experiments_dir: &'a Path,
}

/// Draws one figure; `Ok(Err(reason))` when its data is missing.
fn draw(fig: &Figure, ctx: &Context<'_>, path: &Path) -> Result<std::result::Result<(), String>> {
    let exp = ctx.exp;
    let no_policy = || format!("no trained policy of `{}` given", exp.scenario.name);
    match fig.kind {
        Kind::EnvMap => {
            let b = map::view_bounds(exp, &[]);
            let (w, h) = map::map_size(b, 800);
            let caption = if exp.scenario.is_multi() {
                format!(
                    "{} — each aircraft's start box (± jitter) and goal region",
                    exp.scenario.name
                )
            } else {
                format!("{} — obstacles (blue), goal (+)", exp.scenario.name)
            };
            save_png(path, w, h, |root| {
                let mut chart = map::map_chart(root, &caption, b)?;
                map::draw_world(&mut chart, exp, false)?;
                legend(&mut chart)
            })?;
        }
        Kind::RewardTerm { other } => {
            let other = experiment::load(other, ctx.experiments_dir, &[])?;
            let label = |e: &Experiment| {
                format!(
                    "{}: c1 = {}, c2 = {}, c3 = {} px",
                    e.name(),
                    e.scenario.reward.c_1,
                    e.scenario.reward.c_2,
                    e.scenario.reward.c_3
                )
            };
            let curves = vec![
                (label(exp), exp.scenario.reward.clone()),
                (label(&other), other.scenario.reward.clone()),
            ];
            save_png(path, 1000, 620, |root| curves::reward_term(root, &curves))?;
        }
        Kind::Algorithms => {
            let Some(case) = ctx.case.filter(|c| c.by_algorithm.len() > 1) else {
                return Ok(Err(format!(
                    "no runs of a second algorithm of `{}` given",
                    exp.scenario.name
                )));
            };
            let study: Vec<(String, &[StudyRun])> = case
                .by_algorithm
                .iter()
                .map(|(k, runs)| (k.name().to_string(), runs.as_slice()))
                .collect();
            let names: Vec<&str> = study.iter().map(|(n, _)| n.as_str()).collect();
            let caption = format!(
                "{}: the algorithms side by side ({})",
                exp.scenario.name,
                names.join(", ")
            );
            save_png(path, 1500, 520, |root| {
                curves::algorithm_study(root, &caption, &study)
            })?;
        }
        Kind::RewardCurves => {
            let Some(case) = ctx.case else {
                return Ok(Err(format!(
                    "no training logs of `{}` given",
                    exp.scenario.name
                )));
            };
            let logs: Vec<Vec<LogRow>> = case.logs.iter().map(|(_, l)| l.clone()).collect();
            let Some(b) = curves::band(&logs) else {
                return Ok(Err("training logs have no finished episode".into()));
            };
            let caption = format!("Episode reward mean — {}", exp.scenario.name);
            let bands = [(exp.scenario.name.clone(), b)];
            save_png(path, 1000, 620, |root| {
                curves::reward_curves(root, &caption, &bands)
            })?;
        }
        Kind::HeadingField { every } => {
            let Some(ev) = ctx.ev else {
                return Ok(Err(no_policy()));
            };
            let b = map::view_bounds(exp, &[]);
            let (w, h) = map::map_size(b, 900);
            let caption = format!(
                "{} — {} / {} successful, heading every {every} steps",
                exp.scenario.name, ev.summary.successes, ev.summary.episodes
            );
            save_png(path, w, h, |root| {
                let mut chart = map::map_chart(root, &caption, b)?;
                map::draw_world(&mut chart, exp, true)?;
                map::heading_field(&mut chart, root, &ev.episodes, every)?;
                legend(&mut chart)
            })?;
        }
        Kind::Demo { every, label_every } => {
            let Some(ev) = ctx.ev else {
                return Ok(Err(no_policy()));
            };
            let b = map::view_bounds(exp, &[&ev.demo]);
            let (w, h) = map::map_size(b, 900);
            let caption = format!(
                "{} — test scenario 0, min distance {:.0} m",
                exp.scenario.name, ev.demo.metrics.min_separation_m
            );
            save_png(path, w, h, |root| {
                let mut chart = map::map_chart(root, &caption, b)?;
                map::demo(&mut chart, exp, &ev.demo, every, label_every)?;
                legend(&mut chart)
            })?;
        }
        Kind::MinDistance => {
            let Some(ev) = ctx.ev else {
                return Ok(Err(no_policy()));
            };
            let d: Vec<f32> = ev
                .summary
                .per_episode
                .iter()
                .map(|m| m.min_separation_m)
                .collect();
            let hazard = if exp.scenario.intruders.is_empty() {
                "obstacles"
            } else {
                "intruders"
            };
            let yardstick = registry::yardstick_m(exp);
            let caption = format!("Minimum distance per test episode — {}", exp.scenario.name);
            save_png(path, 1000, 620, |root| {
                curves::min_distance_scatter(root, &caption, &d, yardstick, hazard)
            })?;
        }
        Kind::MultiEpisode { every } => {
            let Some(ep) = ctx.ev.and_then(|e| e.multi_demo.as_ref()) else {
                return Ok(Err(no_policy()));
            };
            let b = map::view_bounds(exp, &[]);
            let (w, h) = map::map_size(b, 900);
            let all = if ep.all_succeeded() {
                "every agent"
            } else {
                "not every agent"
            };
            let closest = ep
                .pairs
                .iter()
                .map(|p| p.min_separation_m)
                .fold(f32::INFINITY, f32::min);
            let caption = format!(
                "{} — test episode 0: {all} at its goal, closest pair {closest:.0} m",
                exp.scenario.name
            );
            save_png(path, w, h, |root| {
                let mut chart = map::map_chart(root, &caption, b)?;
                multi::episode(&mut chart, exp, ep, every)?;
                legend(&mut chart)
            })?;
        }
        Kind::PairSeparation => {
            let Some(m) = ctx.ev.and_then(|e| e.summary.multi.as_ref()) else {
                return Ok(Err(no_policy()));
            };
            let caption = format!(
                "Closest approach of every aircraft pair per test episode — {}",
                exp.scenario.name
            );
            save_png(path, 1200, 620, |root| {
                multi::pair_scatter(root, &caption, &m.pairs, exp.scenario.safety.separation_m)
            })?;
        }
        Kind::Animation => {
            let Some(ev) = ctx.ev else {
                return Ok(Err(no_policy()));
            };
            gif::animate(path, exp, &ev.demo)?;
        }
        Kind::Failures => {
            let Some(case) = ctx.case else {
                return Ok(Err(format!("no runs of `{}` given", exp.scenario.name)));
            };
            let sets = failed_episodes(exp, case)?;
            if sets.is_empty() {
                return Ok(Err(format!(
                    "no evaluated run of `{}` given",
                    exp.scenario.name
                )));
            }
            let all: Vec<&Episode> = sets.iter().flat_map(|(_, e)| e).collect();
            let b = map::failure_bounds(exp, &all);
            let (w, h) = map::map_size(b, 900);
            let episodes = protocol::episodes(&exp.scenario).len();
            let caption = format!(
                "{} — failed test episodes of {} final policies (of {episodes} each)",
                exp.scenario.name,
                sets.len()
            );
            save_png(path, w, h, |root| {
                let mut chart = map::map_chart(root, &caption, b)?;
                map::draw_world(&mut chart, exp, true)?;
                map::failures(&mut chart, exp, &sets)?;
                legend(&mut chart)
            })?;
        }
    }
    Ok(Ok(()))
}

/// Each evaluated run's failed test episodes ("seed k" and its episodes), flown again with
/// its final policy from the indices its `eval_summary.json` records. The episodes are
/// seeded by the protocol, so they fly as recorded; one that does not is an error (the
/// checkpoint and the summary disagree).
fn failed_episodes(exp: &Arc<Experiment>, case: &Case) -> Result<Vec<(String, Vec<Episode>)>> {
    let specs = protocol::episodes(&exp.scenario);
    let mut sets = Vec::new();
    for (dir, _) in &case.logs {
        let run = RunDir::at(dir.clone());
        if !run.has_checkpoint() || !run.eval_summary().is_file() {
            continue;
        }
        let recorded = run.read_eval()?;
        let mismatch = |what: String| {
            Error::Runtime(format!(
                "{}: {what}: the checkpoint and eval_summary.json disagree",
                dir.display()
            ))
        };
        let mut failed = Vec::new();
        for m in recorded.per_episode.iter().filter(|m| !m.success) {
            match specs.get(m.index) {
                Some(s) if s.seed == m.seed => failed.push(*s),
                _ => {
                    return Err(mismatch(format!(
                        "test episode {} is not in the protocol",
                        m.index
                    )));
                }
            }
        }
        let mut episodes = Vec::new();
        if !failed.is_empty() {
            let (mut policy, _, _) = crate::agents::load_policy(&run.checkpoint(), &exp.scenario)?;
            let (_, flown) =
                protocol::evaluate_episodes(exp, policy.as_mut(), &failed, String::new(), &|| {
                    false
                })
                .expect("never stopped");
            if let Some(e) = flown.iter().find(|e| e.metrics.success) {
                return Err(mismatch(format!(
                    "test episode {} is recorded as failed and succeeds when flown again",
                    e.metrics.index
                )));
            }
            episodes = flown;
        }
        let label = match run.read_summary() {
            Ok(s) => format!("seed {}", s.seed),
            Err(_) => dir.display().to_string(),
        };
        sets.push((label, episodes));
    }
    Ok(sets)
}

fn legend<'a, 'b: 'a>(chart: &mut map::MapChart<'a, 'b>) -> std::result::Result<(), String> {
    curves::legend(chart, SeriesLabelPosition::UpperLeft)
}
