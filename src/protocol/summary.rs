//! The protocol's metrics: per episode, their order statistics, and the summary of one
//! policy on one experiment (`eval_summary.json`) with its text table. The episodes are
//! flown by [`crate::protocol::runner`].

use serde::{Deserialize, Serialize};

use crate::protocol::episodes::Trajectory;
use crate::protocol::stats::wilson_interval;
use crate::sim::scenario::ActionMode;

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
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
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
    #[schemars(with = "Option<f32>")]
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
    /// In a multi-agent protocol, which learning aircraft this row is (0 = the first
    /// `control = "learner"` entry); absent for the single ownship.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agent: Option<usize>,
}

/// Order statistics of a sample.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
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

/// One per-step quantity over every step of a protocol's episodes.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
pub struct StepStat {
    /// Mean over the steps.
    pub mean: f64,
    /// 95th percentile over the steps (linear interpolation).
    pub p95: f64,
}

/// How smoothly a policy flies: the ownship's heading change |Δψ| and speed change |Δv|
/// per step, over every step of every episode — what the smoothness penalty
/// (`reward.c_turn`, `reward.c_speed`) pays for, and what a power budget feels.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
pub struct Smoothness {
    /// |Δψ| per step (degrees).
    pub turn_deg: StepStat,
    /// |Δv| per step (m/s; 0 without speed control).
    pub speed_change_mps: StepStat,
    /// Steps measured.
    pub steps: u64,
}

impl Smoothness {
    /// Over the steps of `trajectories` (`None`: no step was flown).
    pub fn of<'a>(trajectories: impl IntoIterator<Item = &'a Trajectory>) -> Option<Smoothness> {
        let (mut turns, mut speeds) = (Vec::new(), Vec::new());
        for t in trajectories {
            for w in t.ownship.windows(2) {
                let turn = crate::sim::wrap_angle(w[1][2] - w[0][2]).abs().to_degrees();
                turns.push(turn);
                speeds.push((w[1][3] - w[0][3]).abs());
            }
        }
        if turns.is_empty() {
            return None;
        }
        let stat = |mut v: Vec<f32>| {
            let mean = v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
            v.sort_by(f32::total_cmp);
            StepStat {
                mean,
                p95: percentile(&v, 95.0) as f64,
            }
        };
        Some(Smoothness {
            steps: turns.len() as u64,
            turn_deg: stat(turns),
            speed_change_mps: stat(speeds),
        })
    }
}

/// Everything the protocol measured for one policy.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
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
    /// Heading and speed changes per step ([`Smoothness`]); absent in summaries written
    /// before it was reported.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub smoothness: Option<Smoothness>,
    /// Mean episode return (the experiment's reward).
    pub mean_return: f64,
    /// With sampled actions: the protocol's first scenario flown with the mean action.
    pub mean_action_episode: Option<EpisodeMetrics>,
    /// Every episode's metrics (in a multi-agent protocol one row per agent and episode).
    pub per_episode: Vec<EpisodeMetrics>,
    /// A multi-agent protocol's all-agents success, pairs and worst agent
    /// ([`crate::protocol::multi::MultiSummary`]); absent for the single ownship.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub multi: Option<crate::protocol::multi::MultiSummary>,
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
                    "episode {:>3}{}  start ({:.0}, {:.0}) m  {}  after {} steps  return {:.2}{near}  min separation {:.1} m",
                    m.index,
                    m.agent.map_or(String::new(), |a| format!(" agent {a}")),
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
        if let Some(m) = &self.smoothness {
            line(
                "turn per step",
                format!("mean {:.2}°  p95 {:.2}°", m.turn_deg.mean, m.turn_deg.p95),
            );
            line(
                "speed change / step",
                format!(
                    "mean {:.2} m/s  p95 {:.2} m/s",
                    m.speed_change_mps.mean, m.speed_change_mps.p95
                ),
            );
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
        if let Some(m) = &self.multi {
            out.push_str(&m.table());
        }
        out
    }
}
