//! Evaluation protocols (paper §4: the 160 boundary starts; 500 seeded episodes) and their
//! metrics, for any [`Policy`].

use std::sync::Arc;

use rapier2d::math::Vector;
use serde::{Deserialize, Serialize};

use crate::env::{Env, UasEnv};
use crate::experiment::{ActionMode, Experiment, Map, Protocol};
use crate::policy::Policy;
use crate::time_limit::TimeLimit;

/// The paper's static test set: points every `spacing_m` along the map boundary,
/// counter-clockwise from the lower-left corner — 160 distinct points for 100 m on the
/// 4 km map. (The list "(0, 100i), (4000, 100i), (100i, 0), (100i, 4000), i = 0..39" names
/// the corner (0, 0) twice and misses (4000, 4000); walking the perimeter gives 160
/// distinct points with the same spacing.)
pub fn boundary_starts(map: &Map, spacing_m: f64) -> Vec<[f64; 2]> {
    let [x0, x1] = map.x_m;
    let [y0, y1] = map.y_m;
    let w = x1 - x0;
    let h = y1 - y0;
    let perimeter = 2.0 * (w + h);
    let n = (perimeter / spacing_m).round() as usize;
    (0..n)
        .map(|k| {
            let s = k as f64 * spacing_m;
            if s < w {
                [x0 + s, y0]
            } else if s < w + h {
                [x1, y0 + (s - w)]
            } else if s < 2.0 * w + h {
                [x1 - (s - w - h), y1]
            } else {
                [x0, y1 - (s - 2.0 * w - h)]
            }
        })
        .collect()
}

/// One episode to run: its seed and, for boundary protocols, its fixed start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeSpec {
    pub index: usize,
    pub seed: u64,
    pub start: Option<[f64; 2]>,
}

/// The episodes of an experiment's protocol.
pub fn episodes(exp: &Experiment) -> Vec<EpisodeSpec> {
    let seed = exp.evaluation.seed;
    match exp.evaluation.protocol {
        Protocol::BoundaryStarts { spacing_m } => boundary_starts(&exp.map, spacing_m)
            .into_iter()
            .enumerate()
            .map(|(i, p)| EpisodeSpec {
                index: i,
                seed: seed.wrapping_add(i as u64),
                start: Some(p),
            })
            .collect(),
        Protocol::SeededEpisodes { episodes } => (0..episodes as usize)
            .map(|i| EpisodeSpec {
                index: i,
                seed: seed.wrapping_add(i as u64),
                start: None,
            })
            .collect(),
    }
}

/// The flown trajectory, one row per state (the initial one included).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    /// x, y (m), heading (rad), speed (m/s).
    pub ownship: Vec<[f32; 4]>,
    /// Intruder positions, `intruders` entries per row.
    pub intruders: Vec<[f32; 2]>,
    pub intruder_count: usize,
    /// Conflict flag per state.
    pub conflict: Vec<bool>,
    /// Distance to the nearest hazard per state (m; infinite without hazards).
    pub separation: Vec<f32>,
}

impl Trajectory {
    fn push(&mut self, env: &UasEnv) {
        let p = env.position();
        self.ownship.push([p.x, p.y, env.heading(), env.speed()]);
        self.intruders
            .extend(env.intruders().iter().map(|i| [i.position.x, i.position.y]));
        self.conflict.push(env.info().conflict);
        self.separation.push(env.info().separation_m);
    }
}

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
    pub index: usize,
    pub seed: u64,
    pub start_m: [f32; 2],
    /// Goal reached without any conflict step.
    pub success: bool,
    pub goal_reached: bool,
    /// Number of steps spent in conflict.
    pub conflict_steps: u32,
    /// Smallest distance to any hazard over the episode (obstacle boundary / intruder);
    /// `null` in JSON when the experiment has no hazard.
    #[serde(with = "f32_non_finite_as_null")]
    pub min_separation_m: f32,
    pub path_length_m: f32,
    /// Distance from the start to the goal region's edge.
    pub straight_line_m: f32,
    /// `path_length_m / straight_line_m`.
    pub path_ratio: f32,
    /// Seconds to reach the goal, for successful episodes.
    pub time_to_goal_s: Option<f32>,
    pub steps: u32,
    pub truncated: bool,
    #[serde(rename = "return")]
    pub return_: f64,
}

/// One episode's metrics and trajectory.
#[derive(Debug, Clone)]
pub struct Episode {
    pub metrics: EpisodeMetrics,
    pub trajectory: Trajectory,
}

/// Runs one episode of `spec` with `policy`.
pub fn run_episode(
    env: &mut TimeLimit<UasEnv>,
    policy: &mut dyn Policy,
    spec: &EpisodeSpec,
    mode: ActionMode,
) -> Episode {
    let dim = env.observation_dim();
    let mut obs = vec![0.0f32; dim];
    let mut action = vec![0.0f32; env.action_dim()];
    env.inner_mut()
        .set_next_start(spec.start.map(|p| Vector::new(p[0] as f32, p[1] as f32)));
    env.reset(Some(spec.seed), &mut obs);
    policy.begin_episode(spec.seed, mode);
    let mut trajectory = Trajectory {
        intruder_count: env.inner().intruders().len(),
        ..Trajectory::default()
    };
    trajectory.push(env.inner());
    let mut return_ = 0.0f64;
    let last = loop {
        policy.act(env.inner(), &obs, &mut action);
        let t = env.step(&action, &mut obs);
        return_ += t.reward as f64;
        trajectory.push(env.inner());
        if t.done() {
            break t;
        }
    };
    let exp = env.inner().experiment();
    let start = env.inner().start();
    let dt = exp.dynamics.dt_s as f32;
    let straight_line = ((env.inner().goal() - start).length() - exp.goal.radius_m as f32).max(1.0);
    let info = last.info;
    let success = info.goal_reached && info.conflict_steps == 0;
    Episode {
        metrics: EpisodeMetrics {
            index: spec.index,
            seed: spec.seed,
            start_m: [start.x, start.y],
            success,
            goal_reached: info.goal_reached,
            conflict_steps: info.conflict_steps,
            min_separation_m: info.min_separation_m,
            path_length_m: info.path_length_m,
            straight_line_m: straight_line,
            path_ratio: info.path_length_m / straight_line,
            time_to_goal_s: success.then_some(info.steps as f32 * dt),
            steps: info.steps,
            truncated: last.truncated,
            return_,
        },
        trajectory,
    }
}

/// Order statistics of a sample.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Spread {
    pub min: f32,
    pub p5: f32,
    pub median: f32,
    pub mean: f32,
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

/// Everything the protocol measured for one policy.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Summary {
    pub experiment: String,
    pub policy: String,
    pub protocol: String,
    pub actions: ActionMode,
    pub episodes: usize,
    pub successes: usize,
    pub success_rate: f64,
    pub goal_reached: usize,
    /// Episodes with at least one conflict step.
    pub conflict_episodes: usize,
    pub conflict_steps: u64,
    pub truncated: usize,
    /// Separation standard the minima are compared with.
    pub separation_m: f64,
    /// Per-episode minimum separation, over episodes.
    pub min_separation_m: Option<Spread>,
    /// Over episodes that reached the goal.
    pub path_ratio: Option<Spread>,
    /// Over successful episodes.
    pub time_to_goal_s: Option<Spread>,
    pub mean_return: f64,
    /// With sampled actions: the protocol's first scenario flown with the mean action.
    pub mean_action_episode: Option<EpisodeMetrics>,
    pub per_episode: Vec<EpisodeMetrics>,
}

/// Runs the experiment's protocol with `policy`. Returns the summary and every episode.
pub fn evaluate(exp: &Arc<Experiment>, policy: &mut dyn Policy) -> (Summary, Vec<Episode>) {
    let specs = episodes(exp);
    let mode = exp.evaluation.actions;
    let mut env = TimeLimit::new(
        UasEnv::new(exp.clone(), exp.evaluation.seed),
        exp.episode.max_steps,
    );
    let runs: Vec<Episode> = specs
        .iter()
        .map(|s| run_episode(&mut env, policy, s, mode))
        .collect();
    let mean_action_episode = (mode == ActionMode::Sampled)
        .then(|| run_episode(&mut env, policy, &specs[0], ActionMode::Mean).metrics);
    let metrics: Vec<EpisodeMetrics> = runs.iter().map(|e| e.metrics.clone()).collect();
    let n = metrics.len();
    let successes = metrics.iter().filter(|m| m.success).count();
    let protocol = match exp.evaluation.protocol {
        Protocol::BoundaryStarts { spacing_m } => {
            format!("{n} boundary starts every {spacing_m} m")
        }
        Protocol::SeededEpisodes { episodes } => {
            format!("{episodes} episodes, seeds {}..", exp.evaluation.seed)
        }
    };
    let summary = Summary {
        experiment: exp.name.clone(),
        policy: policy.name(),
        protocol,
        actions: mode,
        episodes: n,
        successes,
        success_rate: successes as f64 / n.max(1) as f64,
        goal_reached: metrics.iter().filter(|m| m.goal_reached).count(),
        conflict_episodes: metrics.iter().filter(|m| m.conflict_steps > 0).count(),
        conflict_steps: metrics.iter().map(|m| m.conflict_steps as u64).sum(),
        truncated: metrics.iter().filter(|m| m.truncated).count(),
        separation_m: exp.safety.separation_m,
        min_separation_m: Spread::of(
            metrics
                .iter()
                .map(|m| m.min_separation_m)
                .filter(|d| d.is_finite()),
        ),
        path_ratio: Spread::of(
            metrics
                .iter()
                .filter(|m| m.goal_reached)
                .map(|m| m.path_ratio),
        ),
        time_to_goal_s: Spread::of(metrics.iter().filter_map(|m| m.time_to_goal_s)),
        mean_return: metrics.iter().map(|m| m.return_).sum::<f64>() / n.max(1) as f64,
        mean_action_episode,
        per_episode: metrics,
    };
    (summary, runs)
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
                "{} / {} ({:.1} %)",
                self.successes,
                self.episodes,
                100.0 * self.success_rate
            ),
        );
        line("failures", format!("{}", self.episodes - self.successes));
        line(
            "conflicts",
            format!(
                "{} episodes, {} steps (separation {} m)",
                self.conflict_episodes, self.conflict_steps, self.separation_m
            ),
        );
        line("goal reached", format!("{}", self.goal_reached));
        line("truncated", format!("{}", self.truncated));
        line("min separation", spread(&self.min_separation_m, " m"));
        line("path / straight", spread(&self.path_ratio, ""));
        line("time to goal", spread(&self.time_to_goal_s, " s"));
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
