//! The episodes of a protocol (paper §4: the 160 boundary starts; 500 seeded episodes) and
//! how one is flown and recorded.

use rapier2d::math::Vector;

use crate::agents::Policy;
use crate::protocol::summary::EpisodeMetrics;
use crate::sim::Env;

use crate::sim::scenario::{ActionMode, Map, Protocol, Scenario};

/// The paper's static test set: points every `spacing_m` along the map boundary,
/// counter-clockwise from the lower-left corner — 160 distinct points for 100 m on the
/// 4 km map. (The list "(0, 100i), (4000, 100i), (100i, 0), (100i, 4000), i = 0..39" names
/// the corner (0, 0) twice and misses (4000, 4000); walking the perimeter gives 160
/// distinct points with the same spacing.)
pub fn boundary_starts(map: &Map, spacing_m: f64) -> Vec<[f64; 2]> {
    (0..map.boundary_points(spacing_m))
        .map(|k| perimeter_point(map, k as f64 * spacing_m))
        .collect()
}

/// The point `s` metres along the map boundary, counter-clockwise from the lower-left corner.
fn perimeter_point(map: &Map, s: f64) -> [f64; 2] {
    let [x0, x1] = map.x_m;
    let [y0, y1] = map.y_m;
    let (w, h) = (x1 - x0, y1 - y0);
    if s < w {
        [x0 + s, y0]
    } else if s < w + h {
        [x1, y0 + (s - w)]
    } else if s < 2.0 * w + h {
        [x1 - (s - w - h), y1]
    } else {
        [x0, y1 - (s - 2.0 * w - h)]
    }
}

/// Added to the evaluation seed for validation episodes: far from every test seed
/// (`evaluation.seed + i`, i below the protocol's episode count).
pub const VALIDATION_SEED_OFFSET: u64 = 1 << 62;

/// The validation protocol: `n` episodes like the test protocol's that never coincide with
/// them — for seeded protocols, seeds `evaluation.seed + 2⁶² + i`; for boundary protocols,
/// starts drawn (seeded) from the points of the boundary on the start grid (10 m for the
/// paper cases) that are not test starts. Used to choose a policy during training without
/// looking at the test protocol.
pub fn validation_episodes(exp: &Scenario, n: usize) -> Vec<EpisodeSpec> {
    use rand::{Rng, SeedableRng};
    let seed = exp.evaluation.seed.wrapping_add(VALIDATION_SEED_OFFSET);
    match exp.evaluation.protocol {
        Protocol::BoundaryStarts { spacing_m } => {
            let grid = match exp.start {
                crate::sim::scenario::Start::Boundary { grid_m } => grid_m,
                crate::sim::scenario::Start::Box { .. } => spacing_m / 10.0,
            };
            let cells = (exp.map.perimeter_m() / grid).floor() as u64;
            let test = |s: f64| {
                let k = (s / spacing_m).round();
                (s - k * spacing_m).abs() < 1e-6 * spacing_m.max(1.0)
            };
            let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
            (0..n)
                .map(|i| {
                    let s = loop {
                        let s = rng.random_range(0..cells.max(1)) as f64 * grid;
                        if !test(s) {
                            break s;
                        }
                    };
                    EpisodeSpec {
                        index: i,
                        seed: seed.wrapping_add(i as u64),
                        start: Some(perimeter_point(&exp.map, s)),
                    }
                })
                .collect()
        }
        Protocol::SeededEpisodes { .. } => (0..n)
            .map(|i| EpisodeSpec {
                index: i,
                seed: seed.wrapping_add(i as u64),
                start: None,
            })
            .collect(),
    }
}

/// One episode to run: its seed and, for boundary protocols, its fixed start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeSpec {
    /// Position in the protocol.
    pub index: usize,
    /// Seed of the episode (intruders, noise, sampled actions).
    pub seed: u64,
    /// Fixed start (boundary protocols), else drawn from the experiment's start rule.
    pub start: Option<[f64; 2]>,
}

/// The episodes of an experiment's protocol.
pub fn episodes(exp: &Scenario) -> Vec<EpisodeSpec> {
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
    /// Intruders per row of `intruders`.
    pub intruder_count: usize,
    /// Conflict flag per state.
    pub conflict: Vec<bool>,
    /// Distance to the nearest hazard per state (m; infinite without hazards).
    pub separation: Vec<f32>,
}

impl Trajectory {
    fn push(&mut self, env: &crate::sim::UasEnv) {
        let p = env.position();
        self.ownship.push([p.x, p.y, env.heading(), env.speed()]);
        self.intruders
            .extend(env.intruders().iter().map(|i| [i.position.x, i.position.y]));
        self.conflict.push(env.info().conflict);
        self.separation.push(env.info().separation_m);
    }
}

/// One episode's metrics and trajectory.
#[derive(Debug, Clone)]
pub struct Episode {
    /// What the protocol measures.
    pub metrics: EpisodeMetrics,
    /// What was flown.
    pub trajectory: Trajectory,
    /// A multi-agent episode's every aircraft and scripted intruder, start to end (shared by
    /// its agents' rows); `None` for the single ownship.
    pub flights: Option<std::sync::Arc<crate::protocol::multi::Flights>>,
}

/// Runs one episode of `spec` with `policy`.
pub fn run_episode<E: Env>(
    env: &mut E,
    policy: &mut dyn Policy,
    spec: &EpisodeSpec,
    mode: ActionMode,
) -> Episode {
    let mut trajectory = Trajectory::default();
    let metrics = fly_episode(env, policy, spec, mode, &mut |e| {
        trajectory.intruder_count = e.intruders().len();
        trajectory.push(e)
    });
    Episode {
        metrics,
        trajectory,
        flights: None,
    }
}

/// Flies one episode of `spec` with `policy` and returns its metrics, calling `each_state`
/// on every state (the initial one included): the one episode loop of every protocol and
/// assessment.
pub fn fly_episode<E: Env>(
    env: &mut E,
    policy: &mut dyn Policy,
    spec: &EpisodeSpec,
    mode: ActionMode,
    each_state: &mut dyn FnMut(&crate::sim::UasEnv),
) -> EpisodeMetrics {
    let dim = env.observation_dim();
    let mut obs = vec![0.0f32; dim];
    let mut action = vec![0.0f32; env.action_dim()];
    env.unwrapped_mut()
        .set_next_start(spec.start.map(|p| Vector::new(p[0] as f32, p[1] as f32)));
    env.reset(Some(spec.seed), &mut obs);
    policy.begin_episode(spec.seed, mode);
    each_state(env.unwrapped());
    let mut return_ = 0.0f64;
    let last = loop {
        policy.act(env.unwrapped(), &obs, &mut action);
        let t = env.step(&action, &mut obs);
        return_ += t.reward as f64;
        each_state(env.unwrapped());
        if t.done() {
            break t;
        }
    };
    episode_metrics(spec, env.unwrapped(), last.truncated, return_, None)
}

/// The protocol's metrics of the episode `env` has just flown (its step info, start and
/// goal): `truncated` by the time limit, `return_` its summed reward, `agent` the learning
/// aircraft of a multi-agent episode.
pub(crate) fn episode_metrics(
    spec: &EpisodeSpec,
    env: &crate::sim::UasEnv,
    truncated: bool,
    return_: f64,
    agent: Option<usize>,
) -> EpisodeMetrics {
    let exp = env.scenario();
    let start = env.start();
    let dt = exp.dynamics.dt_s as f32;
    let straight_line = ((env.goal() - start).length() - exp.goal.radius_m as f32).max(1.0);
    let info = *env.info();
    let success = info.goal_reached && info.conflict_steps == 0;
    EpisodeMetrics {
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
        truncated,
        return_,
        agent,
    }
}
