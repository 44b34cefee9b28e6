//! The protocol's metrics: per episode, their order statistics, and the summary of one
//! policy on one experiment (`eval_summary.json`).

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::agents::Policy;
use crate::experiment::Experiment;
use crate::protocol::episodes::{Episode, EpisodeSpec, episodes, run_episode};
use crate::sim::make_env;
use crate::sim::scenario::{ActionMode, Protocol};

/// Serde helper: infinite separations (no hazard in the experiment) as JSON `null`.
mod f32_non_finite_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f32, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f32(*v)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
        Ok(Option::<f32>::deserialize(d)?.unwrap_or(f32::INFINITY))
    }
}

/// Metrics of one evaluation episode.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EpisodeMetrics {
    /// Position in the protocol.
    pub index: usize,
    /// Seed of the episode.
    pub seed: u64,
    /// Where the ownship started (m).
    pub start_m: [f32; 2],
    /// Goal reached without any conflict step.
    pub success: bool,
    /// The goal region was reached (with or without conflicts).
    pub goal_reached: bool,
    /// Number of steps spent in conflict.
    pub conflict_steps: u32,
    /// Smallest distance to any hazard over the episode (obstacle boundary / intruder);
    /// `null` in JSON when the experiment has no hazard.
    #[serde(with = "f32_non_finite_as_null")]
    pub min_separation_m: f32,
    /// Distance flown (m).
    pub path_length_m: f32,
    /// Distance from the start to the goal region's edge.
    pub straight_line_m: f32,
    /// `path_length_m / straight_line_m`.
    pub path_ratio: f32,
    /// Seconds to reach the goal, for successful episodes.
    pub time_to_goal_s: Option<f32>,
    /// Steps flown.
    pub steps: u32,
    /// Cut by the time limit.
    pub truncated: bool,
    #[serde(rename = "return")]
    /// Sum of the experiment's rewards.
    pub return_: f64,
}

/// Order statistics of a sample.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Spread {
    /// Smallest value.
    pub min: f32,
    /// 5th percentile (linear interpolation).
    pub p5: f32,
    /// Median.
    pub median: f32,
    /// Mean.
    pub mean: f32,
    /// Largest value.
    pub max: f32,
}

/// Linear-interpolation percentile (numpy's default) of a sorted sample, `q` in [0, 100].
pub fn percentile(sorted: &[f32], q: f64) -> f32 {
    if sorted.is_empty() {
        return f32::NAN;
    }
    let pos = q / 100.0 * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    let w = (pos - lo as f64) as f32;
    sorted[lo] * (1.0 - w) + sorted[hi] * w
}

impl Spread {
    /// `None` for an empty sample.
    pub fn of(values: impl IntoIterator<Item = f32>) -> Option<Spread> {
        let mut v: Vec<f32> = values.into_iter().filter(|x| !x.is_nan()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f32::total_cmp);
        let mean = (v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64) as f32;
        Some(Spread {
            min: v[0],
            p5: percentile(&v, 5.0),
            median: percentile(&v, 50.0),
            mean,
            max: v[v.len() - 1],
        })
    }
}

/// One order statistic of the summary: which episodes it covers and what it measures.
/// Adding an evaluation metric: a field of [`EpisodeMetrics`] (filled in
/// [`crate::protocol::run_episode`]) and, for its order statistics, one entry of [`SPREADS`]
/// — the summary, its table and `eval_summary.json` follow.
pub struct SpreadMetric {
    /// Key in `eval_summary.json` and for [`Summary::spread`].
    pub key: &'static str,
    /// Label in the printed table.
    pub label: &'static str,
    /// Unit suffix in the printed table.
    pub unit: &'static str,
    /// The episode's value, `None` where the statistic does not cover the episode.
    pub of: fn(&EpisodeMetrics) -> Option<f32>,
}

/// Key of the per-episode minimum separation's statistics.
pub const MIN_SEPARATION: &str = "min_separation_m";
/// Key of the path-ratio statistics.
pub const PATH_RATIO: &str = "path_ratio";
/// Key of the time-to-goal statistics.
pub const TIME_TO_GOAL: &str = "time_to_goal_s";

/// The order statistics every summary reports.
pub const SPREADS: &[SpreadMetric] = &[
    SpreadMetric {
        key: MIN_SEPARATION,
        label: "min separation",
        unit: " m",
        // Over every episode with a hazard (infinite when the experiment has none).
        of: |m| m.min_separation_m.is_finite().then_some(m.min_separation_m),
    },
    SpreadMetric {
        key: PATH_RATIO,
        label: "path / straight",
        unit: "",
        // Over the episodes that reached the goal.
        of: |m| m.goal_reached.then_some(m.path_ratio),
    },
    SpreadMetric {
        key: TIME_TO_GOAL,
        label: "time to goal",
        unit: " s",
        // Over the successful episodes.
        of: |m| m.time_to_goal_s,
    },
];

/// Everything the protocol measured for one policy.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Summary {
    /// Experiment name.
    pub experiment: String,
    /// Policy name.
    pub policy: String,
    /// The controller's settings (classical baselines' tuning), when it has any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy_settings: Option<serde_json::Value>,
    /// Protocol in words.
    pub protocol: String,
    /// Mean or sampled actions.
    pub actions: ActionMode,
    /// Episodes flown.
    pub episodes: usize,
    /// Episodes that reached the goal without any conflict step.
    pub successes: usize,
    /// `successes / episodes`.
    pub success_rate: f64,
    /// Wilson 95 % interval of the success rate ([`wilson_interval`]); absent in summaries
    /// written before it was reported.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub success_interval: Option<[f64; 2]>,
    /// Episodes that reached the goal (with or without conflicts).
    pub goal_reached: usize,
    /// Episodes with at least one conflict step.
    pub conflict_episodes: usize,
    /// Conflict steps over all episodes.
    pub conflict_steps: u64,
    /// Episodes cut by the time limit.
    pub truncated: usize,
    /// Separation standard the minima are compared with.
    pub separation_m: f64,
    /// The [`SPREADS`] statistics by key (`None`: no episode covered).
    #[serde(flatten)]
    pub spreads: std::collections::BTreeMap<String, Option<Spread>>,
    /// Mean episode return (the experiment's reward).
    pub mean_return: f64,
    /// With sampled actions: the protocol's first scenario flown with the mean action.
    pub mean_action_episode: Option<EpisodeMetrics>,
    /// Every episode's metrics.
    pub per_episode: Vec<EpisodeMetrics>,
}

/// Mean and sample standard deviation (0 for fewer than two values).
pub fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    let sd = if v.len() > 1 {
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (m, sd)
}

/// Wilson score interval (95 %, z = 1.96) of a success rate of `k` in `n`: it stays inside
/// [0, 1] and is honest at 0 and `n` successes (160 / 160 gives [0.977, 1]).
pub fn wilson_interval(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (k, n, z) = (k as f64, n as f64, 1.959_963_984_540_054_f64);
    let z2 = z * z;
    let center = (k + z2 / 2.0) / (n + z2);
    let half = z / (n + z2) * (k * (n - k) / n + z2 / 4.0).sqrt();
    [(center - half).max(0.0), (center + half).min(1.0)]
}

/// Failed episodes listed by [`Summary::table`].
pub const FAILURES_LISTED: usize = 12;
/// Radius of the starts whose successful returns a failure is compared with (m).
const NEIGHBOUR_M: f32 = 300.0;

impl Summary {
    /// The success rate's Wilson 95 % interval (computed for summaries that lack it).
    pub fn interval(&self) -> [f64; 2] {
        self.success_interval
            .unwrap_or_else(|| wilson_interval(self.successes, self.episodes))
    }

    /// The statistics of `key` (one of [`SPREADS`]), if any episode was covered.
    pub fn spread(&self, key: &str) -> Option<Spread> {
        self.spreads.get(key).copied().flatten()
    }
}

/// Runs the experiment's protocol with `policy`. Returns the summary and every episode.
pub fn evaluate(exp: &Arc<Experiment>, policy: &mut dyn Policy) -> (Summary, Vec<Episode>) {
    evaluate_until(exp, policy, &|| false).expect("never stopped")
}

/// [`evaluate`], abandoned (`None`) as soon as `stop` says so between two episodes — how
/// Ctrl-C during a run's final evaluation is honoured.
pub fn evaluate_until(
    exp: &Arc<Experiment>,
    policy: &mut dyn Policy,
    stop: &dyn Fn() -> bool,
) -> Option<(Summary, Vec<Episode>)> {
    let specs = episodes(&exp.scenario);
    let n = specs.len();
    let protocol = match exp.scenario.evaluation.protocol {
        Protocol::BoundaryStarts { spacing_m } => {
            format!("{n} boundary starts every {spacing_m} m")
        }
        Protocol::SeededEpisodes { episodes } => {
            format!(
                "{episodes} episodes, seeds {}..",
                exp.scenario.evaluation.seed
            )
        }
    };
    evaluate_episodes(exp, policy, &specs, protocol, stop)
}

/// The validation protocol's summary ([`crate::protocol::episodes::validation_episodes`]):
/// what training may choose a policy by.
pub fn validate(exp: &Arc<Experiment>, policy: &mut dyn Policy, n: usize) -> Summary {
    let specs = crate::protocol::episodes::validation_episodes(&exp.scenario, n);
    let label = format!("validation: {n} episodes disjoint from the test protocol");
    evaluate_episodes(exp, policy, &specs, label, &|| false)
        .expect("never stopped")
        .0
}

/// Threads a protocol's episodes run on: `run.threads` where the experiment sets it (one
/// per training when trainings share the machine), else the machine's cores.
fn eval_threads(exp: &Experiment, episodes: usize) -> usize {
    exp.run.threads().clamp(1, episodes.max(1))
}

/// Flies every episode of `specs`, in order; `None` when `stop` said so first. Each
/// episode depends only on its spec (the environment and the policy are reseeded per
/// episode), so the episodes are shared out among [`eval_threads`] threads — copies of
/// `policy` ([`Policy::fork`]) with their own environment — and the result is the same on
/// any number of them. Only the calling thread asks `stop`.
fn fly(
    exp: &Arc<Experiment>,
    policy: &mut dyn Policy,
    specs: &[EpisodeSpec],
    stop: &dyn Fn() -> bool,
) -> Option<Vec<Episode>> {
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering::Relaxed};
    let mode = exp.scenario.evaluation.actions;
    let threads = eval_threads(exp, specs.len());
    let forks: Vec<Box<dyn Policy + Send>> = (1..threads).map_while(|_| policy.fork()).collect();
    let next = AtomicUsize::new(0);
    let abandoned = AtomicBool::new(false);
    // One participant's share: episodes taken one at a time until none is left or the run
    // is abandoned. Helpers pass a `stop` that never fires; only the caller's is real.
    let share = |policy: &mut dyn Policy, stop: &dyn Fn() -> bool| {
        let mut env = make_env(&exp.scenario, exp.scenario.evaluation.seed);
        let mut done = Vec::new();
        while !abandoned.load(Relaxed) {
            if stop() {
                abandoned.store(true, Relaxed);
                break;
            }
            let i = next.fetch_add(1, Relaxed);
            let Some(spec) = specs.get(i) else { break };
            done.push((i, run_episode(&mut env, policy, spec, mode)));
        }
        done
    };
    let mut slots: Vec<Option<Episode>> = (0..specs.len()).map(|_| None).collect();
    std::thread::scope(|scope| {
        let helpers: Vec<_> = forks
            .into_iter()
            .map(|mut p| scope.spawn(move || share(p.as_mut(), &|| false)))
            .collect();
        let mut done = share(policy, stop);
        for h in helpers {
            match h.join() {
                Ok(theirs) => done.extend(theirs),
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
        for (i, e) in done {
            slots[i] = Some(e);
        }
    });
    if abandoned.load(Relaxed) {
        return None;
    }
    Some(
        slots
            .into_iter()
            .map(|e| e.expect("every episode was flown"))
            .collect(),
    )
}

/// Flies `specs` with `policy` (the experiment's action mode) and summarises them; `None`
/// when `stop` said so before the last episode.
pub fn evaluate_episodes(
    exp: &Arc<Experiment>,
    policy: &mut dyn Policy,
    specs: &[EpisodeSpec],
    protocol: String,
    stop: &dyn Fn() -> bool,
) -> Option<(Summary, Vec<Episode>)> {
    let mode = exp.scenario.evaluation.actions;
    let runs = fly(exp, policy, specs, stop)?;
    let mean_action_episode = (mode == ActionMode::Sampled).then(|| {
        let mut env = make_env(&exp.scenario, exp.scenario.evaluation.seed);
        run_episode(&mut env, policy, &specs[0], ActionMode::Mean).metrics
    });
    let metrics: Vec<EpisodeMetrics> = runs.iter().map(|e| e.metrics.clone()).collect();
    let n = metrics.len();
    let successes = metrics.iter().filter(|m| m.success).count();
    let summary = Summary {
        experiment: exp.scenario.name.clone(),
        policy: policy.name(),
        policy_settings: policy.settings(),
        protocol,
        actions: mode,
        episodes: n,
        successes,
        success_rate: successes as f64 / n.max(1) as f64,
        success_interval: Some(wilson_interval(successes, n)),
        goal_reached: metrics.iter().filter(|m| m.goal_reached).count(),
        conflict_episodes: metrics.iter().filter(|m| m.conflict_steps > 0).count(),
        conflict_steps: metrics.iter().map(|m| m.conflict_steps as u64).sum(),
        truncated: metrics.iter().filter(|m| m.truncated).count(),
        separation_m: exp.scenario.safety.separation_m,
        spreads: SPREADS
            .iter()
            .map(|s| {
                (
                    s.key.to_string(),
                    Spread::of(metrics.iter().filter_map(s.of)),
                )
            })
            .collect(),
        mean_return: metrics.iter().map(|m| m.return_).sum::<f64>() / n.max(1) as f64,
        mean_action_episode,
        per_episode: metrics,
    };
    Some((summary, runs))
}

impl Summary {
    /// The human-readable table printed by `workbench eval`.
    pub fn table(&self) -> String {
        let spread = |s: &Option<Spread>, unit: &str| match s {
            Some(s) => format!(
                "min {:.1}{unit}  p5 {:.1}{unit}  median {:.1}{unit}  mean {:.2}{unit}",
                s.min, s.p5, s.median, s.mean
            ),
            None => "n/a".into(),
        };
        let mut out = String::new();
        let mut line = |k: &str, v: String| out.push_str(&format!("  {k:<20} {v}\n"));
        line("experiment", self.experiment.clone());
        line(
            "policy",
            format!("{} ({:?} actions)", self.policy, self.actions).to_lowercase(),
        );
        line("protocol", self.protocol.clone());
        line(
            "success",
            format!(
                "{} / {} ({:.1} %, 95 % interval {:.1}–{:.1} %)",
                self.successes,
                self.episodes,
                100.0 * self.success_rate,
                100.0 * self.interval()[0],
                100.0 * self.interval()[1]
            ),
        );
        line("failures", format!("{}", self.episodes - self.successes));
        // Which episodes fail and how: start, steps flown, return (for the static reward,
        // whether a crash cost less than the neighbours' successful flights).
        let failed: Vec<&EpisodeMetrics> = self.per_episode.iter().filter(|m| !m.success).collect();
        for m in failed.iter().take(FAILURES_LISTED) {
            // What flying it through paid from nearby starts (within 300 m): a failure that
            // pays more than they did is one the reward itself prefers.
            let near: Vec<f64> = self
                .per_episode
                .iter()
                .filter(|o| {
                    o.success
                        && (o.start_m[0] - m.start_m[0]).hypot(o.start_m[1] - m.start_m[1])
                            <= NEIGHBOUR_M
                })
                .map(|o| o.return_)
                .collect();
            let near = if near.is_empty() {
                String::new()
            } else {
                format!(
                    " (successes from starts within {NEIGHBOUR_M} m: {:.2})",
                    near.iter().sum::<f64>() / near.len() as f64
                )
            };
            line(
                "",
                format!(
                    "episode {:>3}  start ({:.0}, {:.0}) m  {}  after {} steps  return {:.2}{near}  min separation {:.1} m",
                    m.index,
                    m.start_m[0],
                    m.start_m[1],
                    if m.conflict_steps > 0 {
                        "conflict"
                    } else if m.truncated {
                        "time limit"
                    } else {
                        "no goal"
                    },
                    m.steps,
                    m.return_,
                    m.min_separation_m
                ),
            );
        }
        if failed.len() > FAILURES_LISTED {
            line(
                "",
                format!(
                    "… {} more in eval_summary.json",
                    failed.len() - FAILURES_LISTED
                ),
            );
        }
        line(
            "conflicts",
            format!(
                "{} episodes, {} steps (separation {} m)",
                self.conflict_episodes, self.conflict_steps, self.separation_m
            ),
        );
        line("goal reached", format!("{}", self.goal_reached));
        line("truncated", format!("{}", self.truncated));
        for s in SPREADS {
            line(s.label, spread(&self.spread(s.key), s.unit));
        }
        line("mean return", format!("{:.3}", self.mean_return));
        if let Some(m) = &self.mean_action_episode {
            line(
                "mean-action episode",
                format!(
                    "success {}, min separation {:.1} m, {} conflict steps, {} steps",
                    m.success, m.min_separation_m, m.conflict_steps, m.steps
                ),
            );
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn on_threads(name: &str, threads: usize, episodes: u32) -> Arc<Experiment> {
        let overrides = [
            format!("run.threads={threads}"),
            format!("evaluation.protocol.episodes={episodes}"),
        ];
        let seeded = name.starts_with("moving");
        let set: &[String] = if seeded { &overrides } else { &overrides[..1] };
        Arc::new(crate::experiment::load(name, std::path::Path::new("no-such-dir"), set).unwrap())
    }

    #[test]
    fn episodes_shared_among_threads_give_the_serial_result() {
        for name in ["static_circle_noisy_position", "moving_stochastic"] {
            let score = |threads: usize| {
                let exp = on_threads(name, threads, 40);
                let mut p =
                    crate::agents::baseline("velocity_obstacle", &exp.scenario, &exp.baselines)
                        .unwrap();
                let s = evaluate(&exp, p.as_mut()).0;
                serde_json::to_string(&s.per_episode).unwrap()
            };
            let serial = score(1);
            assert_eq!(score(2), serial, "{name}: 2 threads");
            assert_eq!(score(5), serial, "{name}: 5 threads");
        }
        // The thread count is capped by the episodes.
        assert_eq!(eval_threads(&on_threads("moving_stochastic", 8, 3), 3), 3);
        assert_eq!(eval_threads(&on_threads("moving_stochastic", 8, 3), 0), 1);
    }

    #[test]
    fn a_stop_abandons_a_parallel_evaluation() {
        let exp = on_threads("moving_stochastic", 2, 200);
        let mut p = crate::agents::baseline("straight", &exp.scenario, &exp.baselines).unwrap();
        let asked = std::cell::Cell::new(0);
        let stop = || {
            asked.set(asked.get() + 1);
            asked.get() > 3
        };
        assert!(evaluate_until(&exp, p.as_mut(), &stop).is_none());
        assert!(evaluate_until(&exp, p.as_mut(), &|| false).is_some());
    }
}
