//! A multi-agent scenario's protocol: every seeded episode flown with one policy on every
//! learning aircraft (the others by their `[[aircraft]]` controller), measured per agent
//! (the single-ownship metrics, one row per learning aircraft and episode) and as a whole:
//! all-agents success, conflict pairs, the closest approach of every pair, the worst agent's
//! path ratio ([`MultiSummary`]).

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::agents::Policy;
use crate::protocol::episodes::{Episode, EpisodeSpec, Trajectory, episode_metrics};
use crate::protocol::stats::wilson_interval;
use crate::protocol::summary::Spread;
use crate::sim::multi_env::{MultiEnv, Outcome, PairStats};
use crate::sim::scenario::ActionMode;

/// One aircraft's flight over a multi-agent episode: a row per state while it flew (the
/// initial one included), so row `t` is step `t` of the episode.
#[derive(Debug, Clone, Default)]
pub struct AircraftFlight {
    /// x, y (m), heading (rad), speed (m/s).
    pub states: Vec<[f32; 4]>,
    /// Whether the state was in conflict (within the separation of any hazard).
    pub conflict: Vec<bool>,
    /// Distance to its nearest hazard (m; infinite without one).
    pub separation: Vec<f32>,
}

/// Everything that flew in one multi-agent episode, from its start to its end: what a
/// recording replays.
#[derive(Debug, Clone, Default)]
pub struct Flights {
    /// Every aircraft, learners and others, in list order.
    pub aircraft: Vec<AircraftFlight>,
    /// Every scripted intruder's path (x, y per state of the episode).
    pub intruders: Vec<Vec<[f32; 2]>>,
}

impl Flights {
    /// States of the episode (its longest flight).
    pub fn len(&self) -> usize {
        self.aircraft
            .iter()
            .map(|a| a.states.len())
            .max()
            .unwrap_or(0)
    }
    /// No state recorded.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One multi-agent episode: each learning aircraft's metrics and trajectory, every aircraft's
/// flight, every pair's closest approach.
#[derive(Debug, Clone)]
pub struct MultiEpisode {
    /// One per learning aircraft, in list order (each carries [`MultiEpisode::flights`]).
    pub agents: Vec<Episode>,
    /// Every aircraft's and scripted intruder's flight.
    pub flights: Arc<Flights>,
    /// Every pair of aircraft.
    pub pairs: Vec<PairStats>,
}

impl MultiEpisode {
    /// Every learning aircraft reached its goal without a conflict step.
    pub fn all_succeeded(&self) -> bool {
        self.agents.iter().all(|a| a.metrics.success)
    }
}

/// Flies one episode of `spec`: `policy` on every learning aircraft, `pilots[k]` on the
/// others.
pub fn run_multi_episode(
    env: &mut MultiEnv,
    policy: &mut dyn Policy,
    pilots: &mut [Option<Box<dyn Policy + Send>>],
    spec: &EpisodeSpec,
    mode: ActionMode,
) -> MultiEpisode {
    let n = env.aircraft_count();
    let a = env.action_dim();
    env.reset(Some(spec.seed));
    policy.begin_episode(spec.seed, mode);
    for p in pilots.iter_mut().flatten() {
        p.begin_episode(spec.seed, mode);
    }
    let mut actions = vec![0.0f32; n * a];
    let mut flights = Flights {
        aircraft: vec![AircraftFlight::default(); n],
        intruders: Vec::new(),
    };
    let mut trajectories: Vec<Trajectory> = vec![Trajectory::default(); n];
    let mut returns = vec![0.0f64; n];
    let record = |env: &MultiEnv, k: usize, flights: &mut Flights, t: &mut Trajectory| {
        let e = env.aircraft(k);
        let p = e.position();
        let row = [p.x, p.y, e.heading(), e.speed()];
        let f = &mut flights.aircraft[k];
        f.states.push(row);
        f.conflict.push(e.info().conflict);
        f.separation.push(e.info().separation_m);
        t.ownship.push(row);
        // Its hazards as a fixed list: the scripted intruders, then every other aircraft
        // (where it is, or where it left the airspace).
        let others = (0..env.aircraft_count()).filter(|&j| j != k);
        t.intruders.extend(
            env.intruders()
                .iter()
                .map(|i| i.position)
                .chain(others.map(|j| env.aircraft(j).position()))
                .map(|p| [p.x, p.y]),
        );
        t.intruder_count = env.intruders().len() + env.aircraft_count() - 1;
        t.conflict.push(e.info().conflict);
        t.separation.push(e.info().separation_m);
    };
    for (k, t) in trajectories.iter_mut().enumerate() {
        record(env, k, &mut flights, t);
    }
    let mut intruder_paths: Vec<Vec<[f32; 2]>> = vec![Vec::new(); env.intruders().len()];
    let record_intruders = |env: &MultiEnv, out: &mut Vec<Vec<[f32; 2]>>| {
        for (path, i) in out.iter_mut().zip(env.intruders()) {
            path.push([i.position.x, i.position.y]);
        }
    };
    record_intruders(env, &mut intruder_paths);
    while !env.done() {
        for k in 0..n {
            if !env.flying(k) {
                continue;
            }
            let row = &mut actions[k * a..(k + 1) * a];
            let aircraft = env.aircraft(k);
            match &mut pilots[k] {
                Some(p) => p.act(aircraft, env.observation(k), row),
                None => policy.act(aircraft, env.observation(k), row),
            }
        }
        env.step(&actions);
        record_intruders(env, &mut intruder_paths);
        for k in 0..n {
            if let Some(t) = env.transition(k) {
                returns[k] += t.reward as f64;
                record(env, k, &mut flights, &mut trajectories[k]);
            }
        }
    }
    flights.intruders = intruder_paths;
    let flights = Arc::new(flights);
    let agents = env
        .learners()
        .iter()
        .enumerate()
        .map(|(agent, &k)| {
            let truncated = env.outcome(k) == Outcome::Truncated;
            let metrics =
                episode_metrics(spec, env.aircraft(k), truncated, returns[k], Some(agent));
            Episode {
                metrics,
                trajectory: std::mem::take(&mut trajectories[k]),
                flights: Some(flights.clone()),
            }
        })
        .collect();
    MultiEpisode {
        agents,
        flights,
        pairs: env.pairs().to_vec(),
    }
}

/// One pair of aircraft over the protocol.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
pub struct PairSummary {
    /// The first aircraft (its `[[aircraft]]` index).
    pub a: usize,
    /// The second aircraft.
    pub b: usize,
    /// Episodes in which the two came closer than the separation standard.
    pub conflict_episodes: usize,
    /// The pair's closest approach per episode (m), in protocol order: the scatter figure's
    /// points.
    pub min_separation_m: Vec<f32>,
}

/// What a multi-agent protocol measures beyond the per-agent rows (`multi` in
/// `eval_summary.json`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
pub struct MultiSummary {
    /// Multi-agent episodes flown (the summary's `episodes` counts agent-episodes).
    pub episodes: usize,
    /// Learning aircraft per episode (the agents the policy flies).
    pub agents: usize,
    /// Aircraft per episode, the other controllers' included.
    pub aircraft: usize,
    /// Episodes in which every agent reached its goal without a conflict step.
    pub all_agents_successes: usize,
    /// `all_agents_successes / episodes`.
    pub all_agents_success_rate: f64,
    /// Wilson 95 % interval of that rate.
    pub all_agents_success_interval: [f64; 2],
    /// Successes of each agent (learning aircraft in list order) over the episodes.
    pub agent_successes: Vec<usize>,
    /// Pairs of aircraft in conflict, each pair counted once per episode, summed over the
    /// episodes.
    pub conflict_pairs: usize,
    /// The closest approach of any pair in each episode (m): its statistics.
    pub min_pairwise_separation_m: Option<Spread>,
    /// The worst (largest) agent path ratio of each episode where every agent reached its
    /// goal: its statistics.
    pub worst_path_ratio: Option<Spread>,
    /// Every pair of aircraft.
    pub pairs: Vec<PairSummary>,
}

impl MultiSummary {
    /// The summary of `episodes` of a scenario with `aircraft` aircraft.
    pub fn of(episodes: &[MultiEpisode], aircraft: usize) -> MultiSummary {
        let n = episodes.len();
        let agents = episodes.first().map_or(0, |e| e.agents.len());
        let all = episodes.iter().filter(|e| e.all_succeeded()).count();
        let mut pairs: Vec<PairSummary> = episodes
            .first()
            .map(|e| {
                e.pairs
                    .iter()
                    .map(|p| PairSummary {
                        a: p.a,
                        b: p.b,
                        conflict_episodes: 0,
                        min_separation_m: Vec::with_capacity(n),
                    })
                    .collect()
            })
            .unwrap_or_default();
        for e in episodes {
            for (s, p) in pairs.iter_mut().zip(&e.pairs) {
                s.conflict_episodes += usize::from(p.conflict);
                s.min_separation_m.push(p.min_separation_m);
            }
        }
        MultiSummary {
            episodes: n,
            agents,
            aircraft,
            all_agents_successes: all,
            all_agents_success_rate: all as f64 / n.max(1) as f64,
            all_agents_success_interval: wilson_interval(all, n),
            agent_successes: (0..agents)
                .map(|k| {
                    episodes
                        .iter()
                        .filter(|e| e.agents[k].metrics.success)
                        .count()
                })
                .collect(),
            conflict_pairs: pairs.iter().map(|p| p.conflict_episodes).sum(),
            min_pairwise_separation_m: Spread::of(episodes.iter().filter_map(|e| {
                e.pairs
                    .iter()
                    .map(|p| p.min_separation_m)
                    .min_by(f32::total_cmp)
            })),
            worst_path_ratio: Spread::of(
                episodes
                    .iter()
                    .filter(|e| e.agents.iter().all(|a| a.metrics.goal_reached))
                    .filter_map(|e| {
                        e.agents
                            .iter()
                            .map(|a| a.metrics.path_ratio)
                            .max_by(f32::total_cmp)
                    }),
            ),
            pairs,
        }
    }

    /// The lines `workbench eval` adds for a multi-agent protocol.
    pub fn table(&self) -> String {
        let mut out = String::new();
        let mut line = |k: &str, v: String| out.push_str(&format!("  {k:<20} {v}\n"));
        let [lo, hi] = self.all_agents_success_interval;
        line(
            "all agents success",
            format!(
                "{} / {} episodes ({:.1} %, 95 % interval {:.1}–{:.1} %), {} agents of {} aircraft",
                self.all_agents_successes,
                self.episodes,
                100.0 * self.all_agents_success_rate,
                100.0 * lo,
                100.0 * hi,
                self.agents,
                self.aircraft
            ),
        );
        line(
            "per agent",
            self.agent_successes
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(" / "),
        );
        line(
            "conflict pairs",
            format!(
                "{} (each pair once per episode, {} pairs per episode)",
                self.conflict_pairs,
                self.pairs.len()
            ),
        );
        let spread = |s: &Option<Spread>, unit: &str| match s {
            Some(s) => format!(
                "min {:.1}{unit}  p5 {:.1}{unit}  median {:.1}{unit}  mean {:.2}{unit}",
                s.min, s.p5, s.median, s.mean
            ),
            None => "n/a".into(),
        };
        line(
            "min pair separation",
            spread(&self.min_pairwise_separation_m, " m"),
        );
        line("worst path / str.", spread(&self.worst_path_ratio, ""));
        out
    }
}
