//! Several aircraft in one airspace (a scenario's `[[aircraft]]`): each flies the paper's
//! point-mass dynamics as a [`UasEnv`] of its own, with the scripted intruders and every
//! other aircraft still in the airspace as its traffic — so each aircraft observes its
//! neighbours through the intruder slots (nearest-k), is paid the paper's reward against
//! them and is assessed against them exactly as the single ownship is against intruders.
//!
//! An episode: the first aircraft's generator draws every start and goal (± `multi.jitter_m`)
//! and then the scripted intruders under the spawn rule (clear of every start and goal), so
//! that a scenario with one learning aircraft flies exactly as its single-ownship form. Per
//! step every aircraft still flying moves ([`UasEnv::fly`]), then the intruders, then each
//! aircraft is assessed against the others' segments ([`UasEnv::land`]). An aircraft that
//! reaches its goal leaves the airspace (terminated), as does one in conflict where
//! `multi.conflict_ends = "aircraft"`; `"episode"` ends every aircraft on any conflict. At
//! `episode.max_steps`, or once no learning aircraft is left, the rest are truncated.

use std::sync::Arc;

use rapier2d::math::Vector;

use crate::sim::env::{StepInfo, Transition};
use crate::sim::scenario::multi::{ConflictEnds, Control};
use crate::sim::scenario::{Scenario, StartBox};
use crate::sim::spawn;
use crate::sim::uas_env::{AircraftState, Flight, Intruder, UasEnv};

/// How an aircraft's flight ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Still in the airspace.
    Flying,
    /// Reached its goal region (terminated).
    Arrived,
    /// Ended by a conflict (terminated; `multi.conflict_ends`).
    Conflict,
    /// Cut by the time limit, or left when no learning aircraft remained (truncated).
    Truncated,
}

/// The closest approach of one pair of aircraft over an episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairStats {
    /// The two aircraft (`a < b`).
    pub a: usize,
    /// The second aircraft.
    pub b: usize,
    /// Smallest distance between them while both flew (continuous over each step), m.
    pub min_separation_m: f32,
    /// Whether they came closer than the separation standard (counted once per pair).
    pub conflict: bool,
}

/// A multi-agent episode mid-flight, between two steps: every aircraft's state, the scripted
/// intruders, how each flight stands, every pair's closest approach so far, the step count
/// and each aircraft's observation (floats as their bits), so that a resumed training run
/// continues it bit for bit.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MultiEnvState {
    aircraft: Vec<AircraftState>,
    /// Position and velocity of each scripted intruder.
    intruders: Vec<[u32; 4]>,
    outcome: Vec<Outcome>,
    /// Each pair's closest approach so far and whether it was a conflict.
    pairs: Vec<(u32, bool)>,
    steps: u32,
    obs: Vec<u32>,
}

/// N aircraft, scripted intruders and obstacles: one multi-agent episode at a time.
#[derive(Clone)]
pub struct MultiEnv {
    base: Arc<Scenario>,
    aircraft: Vec<UasEnv>,
    control: Vec<Control>,
    /// Indices of the learning aircraft, in list order: the agents.
    learners: Vec<usize>,
    intruders: Vec<Intruder>,
    outcome: Vec<Outcome>,
    pairs: Vec<PairStats>,
    steps: u32,
    max_steps: u32,
    obs_dim: usize,
    /// Each aircraft's last observation, `aircraft × obs_dim` (stale once it has left).
    obs: Vec<f32>,
    /// Each aircraft's last transition (`None` where it did not fly the last step).
    last: Vec<Option<Transition>>,
    // Scratch.
    flights: Vec<Option<Flight>>,
    positions_before: Vec<Vector>,
    intruders_before: Vec<Vector>,
    now: Vec<Intruder>,
    traffic: Vec<Intruder>,
    traffic_before: Vec<Vector>,
    traffic_control: Vec<Option<Control>>,
}

fn v2(p: [f64; 2]) -> Vector {
    Vector::new(p[0] as f32, p[1] as f32)
}

impl MultiEnv {
    /// The environment of a multi-agent scenario, seeded with `seed` (aircraft `k`'s own
    /// stream — position noise — with `seed + k`); call `reset` before stepping.
    pub fn new(base: Arc<Scenario>, seed: u64) -> Self {
        assert!(
            base.is_multi(),
            "MultiEnv needs a scenario with [[aircraft]]"
        );
        let n = base.aircraft.len();
        let mut own = (*base).clone();
        // Every aircraft's slots at the scenario's layout (its traffic count varies).
        own.observation.nearest_intruders = Some(base.intruder_slots() as u32);
        let own = Arc::new(own);
        let control: Vec<Control> = base.aircraft.iter().map(|a| a.control).collect();
        let aircraft: Vec<UasEnv> = (0..n)
            .map(|k| {
                let mut e = UasEnv::new(own.clone(), seed.wrapping_add(k as u64));
                e.set_control(control[k]);
                e
            })
            .collect();
        let learners = (0..n).filter(|&k| control[k] == Control::Learner).collect();
        let obs_dim = base.observation_dim();
        let pairs = (0..n)
            .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
            .map(|(a, b)| PairStats {
                a,
                b,
                min_separation_m: f32::INFINITY,
                conflict: false,
            })
            .collect();
        MultiEnv {
            max_steps: base.episode.max_steps,
            base,
            aircraft,
            control,
            learners,
            intruders: Vec::new(),
            outcome: vec![Outcome::Flying; n],
            pairs,
            steps: 0,
            obs_dim,
            obs: vec![0.0; n * obs_dim],
            last: vec![None; n],
            flights: vec![None; n],
            positions_before: vec![Vector::ZERO; n],
            intruders_before: Vec::new(),
            now: Vec::new(),
            traffic: Vec::new(),
            traffic_before: Vec::new(),
            traffic_control: Vec::new(),
        }
    }

    /// The scenario.
    pub fn scenario(&self) -> &Arc<Scenario> {
        &self.base
    }
    /// Number of aircraft.
    pub fn aircraft_count(&self) -> usize {
        self.aircraft.len()
    }
    /// Aircraft `k`'s own environment: its state, goal and traffic (what a classical
    /// controller reads).
    pub fn aircraft(&self, k: usize) -> &UasEnv {
        &self.aircraft[k]
    }
    /// Who flies aircraft `k`.
    pub fn control(&self, k: usize) -> Control {
        self.control[k]
    }
    /// The learning aircraft's indices (the agents), in list order.
    pub fn learners(&self) -> &[usize] {
        &self.learners
    }
    /// How each aircraft's flight stands.
    pub fn outcome(&self, k: usize) -> Outcome {
        self.outcome[k]
    }
    /// Whether aircraft `k` is still in the airspace.
    pub fn flying(&self, k: usize) -> bool {
        self.outcome[k] == Outcome::Flying
    }
    /// Whether the episode is over (no aircraft flying).
    pub fn done(&self) -> bool {
        self.outcome.iter().all(|&o| o != Outcome::Flying)
    }
    /// Steps of the episode.
    pub fn steps(&self) -> u32 {
        self.steps
    }
    /// The scripted intruders.
    pub fn intruders(&self) -> &[Intruder] {
        &self.intruders
    }
    /// Length of one aircraft's observation.
    pub fn observation_dim(&self) -> usize {
        self.obs_dim
    }
    /// Length of one aircraft's action.
    pub fn action_dim(&self) -> usize {
        self.base.action_dim()
    }
    /// Aircraft `k`'s last observation.
    pub fn observation(&self, k: usize) -> &[f32] {
        &self.obs[k * self.obs_dim..(k + 1) * self.obs_dim]
    }
    /// Aircraft `k`'s last transition (`None` where it did not fly the last step).
    pub fn transition(&self, k: usize) -> Option<&Transition> {
        self.last[k].as_ref()
    }
    /// Every pair of aircraft's closest approach so far.
    pub fn pairs(&self) -> &[PairStats] {
        &self.pairs
    }

    /// The episode between two steps ([`MultiEnvState`]).
    pub fn state(&self) -> MultiEnvState {
        MultiEnvState {
            aircraft: self.aircraft.iter().map(UasEnv::aircraft_state).collect(),
            intruders: self
                .intruders
                .iter()
                .map(|i| [i.position.x, i.position.y, i.velocity.x, i.velocity.y].map(f32::to_bits))
                .collect(),
            outcome: self.outcome.clone(),
            pairs: self
                .pairs
                .iter()
                .map(|p| (p.min_separation_m.to_bits(), p.conflict))
                .collect(),
            steps: self.steps,
            obs: self.obs.iter().map(|o| o.to_bits()).collect(),
        }
    }

    /// Puts back an episode taken by [`MultiEnv::state`] from an environment of the same
    /// scenario; an error when its aircraft, intruders or observations do not fit.
    pub fn restore(&mut self, s: &MultiEnvState) -> Result<(), String> {
        let n = self.aircraft.len();
        if s.aircraft.len() != n
            || s.outcome.len() != n
            || s.pairs.len() != self.pairs.len()
            || s.intruders.len() > self.base.intruders.len()
        {
            return Err(format!(
                "a multi-agent episode state of {} aircraft and {} intruders, the scenario has \
                 {n} and at most {}",
                s.aircraft.len(),
                s.intruders.len(),
                self.base.intruders.len()
            ));
        }
        if s.obs.len() != self.obs.len() {
            return Err(format!(
                "a multi-agent episode state of {} observation values, the scenario's aircraft \
                 have {}",
                s.obs.len(),
                self.obs.len()
            ));
        }
        for (env, a) in self.aircraft.iter_mut().zip(&s.aircraft) {
            env.restore_aircraft(a)?;
        }
        let f = f32::from_bits;
        self.intruders = s
            .intruders
            .iter()
            .map(|b| Intruder {
                position: Vector::new(f(b[0]), f(b[1])),
                velocity: Vector::new(f(b[2]), f(b[3])),
            })
            .collect();
        self.outcome.clone_from(&s.outcome);
        for (p, &(d, c)) in self.pairs.iter_mut().zip(&s.pairs) {
            p.min_separation_m = f(d);
            p.conflict = c;
        }
        self.steps = s.steps;
        self.obs = s.obs.iter().map(|&b| f(b)).collect();
        self.last.iter_mut().for_each(|t| *t = None);
        Ok(())
    }

    /// MAPPO's global state (Yu et al. 2022, the environment-provided state; a critic's
    /// input, never a policy's) into `out` ([`Scenario::global_state_dim`] values): per
    /// aircraft in list order its position, velocity and goal, then 1 while it flies and 0
    /// once it has left (its velocity then 0, its position where it left); then per
    /// scripted intruder its position and velocity. An aircraft cut by the time limit reads as
    /// flying (the state its flight was cut in is what a truncated row bootstraps from).
    /// Positions and goals are relative to the
    /// map's centre over its half extents (−1 … 1 inside the airspace), velocities over the
    /// fastest speed the scenario allows (the top of `dynamics.speed_range_mps`, or the
    /// initial speed when faster).
    pub fn global_state(&self, out: &mut [f32]) {
        use crate::sim::scenario::multi::{STATE_PER_AIRCRAFT, STATE_PER_INTRUDER};
        assert_eq!(
            out.len(),
            self.base.global_state_dim(),
            "global state length"
        );
        let map = &self.base.map;
        let centre = [
            0.5 * (map.x_m[0] + map.x_m[1]),
            0.5 * (map.y_m[0] + map.y_m[1]),
        ];
        let half = [
            (0.5 * (map.x_m[1] - map.x_m[0])).max(1e-9),
            (0.5 * (map.y_m[1] - map.y_m[0])).max(1e-9),
        ];
        let dynamics = &self.base.dynamics;
        let v_max = dynamics.speed_range_mps[1]
            .max(dynamics.initial_speed_mps)
            .max(1e-9);
        let pos = |p: Vector| {
            [
                ((p.x as f64 - centre[0]) / half[0]) as f32,
                ((p.y as f64 - centre[1]) / half[1]) as f32,
            ]
        };
        let vel = |v: Vector| [(v.x as f64 / v_max) as f32, (v.y as f64 / v_max) as f32];
        let (aircraft, intruders) = out.split_at_mut(STATE_PER_AIRCRAFT * self.aircraft.len());
        for (k, row) in aircraft.chunks_exact_mut(STATE_PER_AIRCRAFT).enumerate() {
            let e = &self.aircraft[k];
            let flying = matches!(self.outcome[k], Outcome::Flying | Outcome::Truncated);
            let v = if flying {
                vel(e.velocity())
            } else {
                [0.0, 0.0]
            };
            let [px, py] = pos(e.position());
            let [gx, gy] = pos(e.goal());
            row.copy_from_slice(&[px, py, v[0], v[1], gx, gy, f32::from(u8::from(flying))]);
        }
        for (i, row) in intruders.chunks_exact_mut(STATE_PER_INTRUDER).enumerate() {
            // (An intruder the spawn rule could not place reads as zeros.)
            let Some(it) = self.intruders.get(i) else {
                row.fill(0.0);
                continue;
            };
            let [px, py] = pos(it.position);
            let [vx, vy] = vel(it.velocity);
            row.copy_from_slice(&[px, py, vx, vy]);
        }
    }

    /// Starts an episode: `Some(seed)` reseeds every aircraft's generator (`seed + k`),
    /// `None` continues their streams. Returns each aircraft's step info.
    pub fn reset(&mut self, seed: Option<u64>) -> Vec<StepInfo> {
        if let Some(s) = seed {
            for (k, a) in self.aircraft.iter_mut().enumerate() {
                a.reseed(s.wrapping_add(k as u64));
            }
        }
        let n = self.aircraft.len();
        let (starts, goals) = self.draw_episode();
        self.steps = 0;
        self.outcome.iter_mut().for_each(|o| *o = Outcome::Flying);
        self.last.iter_mut().for_each(|t| *t = None);
        for p in &mut self.pairs {
            p.min_separation_m = f32::INFINITY;
            p.conflict = false;
        }
        // Every aircraft at its start heading at its goal, before any traffic is read.
        let mut infos = Vec::with_capacity(n);
        let speed = self.base.dynamics.initial_speed_mps as f32;
        let initial: Vec<Intruder> = (0..n)
            .map(|k| {
                let d = goals[k] - starts[k];
                let h = d.y.atan2(d.x);
                Intruder {
                    position: starts[k],
                    velocity: speed * Vector::new(h.cos(), h.sin()),
                }
            })
            .collect();
        let here: Vec<Vector> = initial.iter().map(|i| i.position).collect();
        let intruders_here: Vec<Vector> = self.intruders.iter().map(|i| i.position).collect();
        for k in 0..n {
            self.traffic_of(k, &initial, &here, &intruders_here);
            let d = self.obs_dim;
            let (traffic, control) = (&self.traffic, &self.traffic_control);
            infos.push(self.aircraft[k].begin_at(
                starts[k],
                goals[k],
                traffic,
                control,
                &mut self.obs[k * d..(k + 1) * d],
            ));
        }
        self.record_pairs(&here);
        infos
    }

    /// The starts, goals and scripted intruders of an episode from the first aircraft's
    /// generator: per aircraft its start (the box's x, then y) and, with jitter, the
    /// start's and goal's offsets; then each intruder under the spawn rule, clear of every
    /// start and goal. The starts are drawn again while an intruder cannot be placed.
    fn draw_episode(&mut self) -> (Vec<Vector>, Vec<Vector>) {
        let base = self.base.clone();
        let n = base.aircraft.len();
        let jitter = base.multi_settings().jitter_m;
        let boxes: Vec<StartBox> = (0..n).map(|k| base.aircraft_start(k)).collect();
        let min_d = base.spawn.min_intruder_distance_m as f32;
        let rng = self.aircraft[0].rng_mut();
        let (mut starts, mut goals) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for _ in 0..spawn::START_REDRAWS {
            starts.clear();
            goals.clear();
            for (k, b) in boxes.iter().enumerate() {
                let x = spawn::uniform(rng, b.x_m);
                let y = spawn::uniform(rng, b.y_m);
                let mut start = v2([x, y]);
                let mut goal = v2(base.aircraft_goal(k));
                if jitter > 0.0 {
                    let j = [-jitter, jitter];
                    start += v2([spawn::uniform(rng, j), spawn::uniform(rng, j)]);
                    goal += v2([spawn::uniform(rng, j), spawn::uniform(rng, j)]);
                }
                starts.push(start);
                goals.push(goal);
            }
            let avoid: Vec<Vector> = starts.iter().chain(&goals).copied().collect();
            self.intruders.clear();
            let mut placed = true;
            for spec in &base.intruders {
                let Some(position) =
                    spawn::origin_clear_of(rng, spec, &avoid, min_d, spawn::ORIGIN_TRIES)
                else {
                    placed = false;
                    break;
                };
                let heading = (spawn::uniform(rng, spec.heading_deg) as f32).to_radians();
                let velocity = spec.speed_mps as f32 * Vector::new(heading.cos(), heading.sin());
                self.intruders.push(Intruder { position, velocity });
            }
            if placed {
                break;
            }
        }
        (starts, goals)
    }

    /// Aircraft `k`'s traffic into the scratch lists: the scripted intruders (now, and
    /// `intruders_before`), then every other aircraft still flying (`now[j]`, and
    /// `aircraft_before[j]`).
    fn traffic_of(
        &mut self,
        k: usize,
        now: &[Intruder],
        aircraft_before: &[Vector],
        intruders_before: &[Vector],
    ) {
        self.traffic.clear();
        self.traffic_control.clear();
        self.traffic_before.clear();
        self.traffic.extend_from_slice(&self.intruders);
        self.traffic_before.extend_from_slice(intruders_before);
        self.traffic_control
            .extend(std::iter::repeat_n(None, self.intruders.len()));
        for j in 0..self.aircraft.len() {
            if j != k && self.outcome[j] == Outcome::Flying {
                self.traffic.push(now[j]);
                self.traffic_before.push(aircraft_before[j]);
                self.traffic_control.push(Some(self.control[j]));
            }
        }
    }

    /// Steps every aircraft still flying with its row of `actions` (`aircraft × act_dim`;
    /// the rows of aircraft that have left are ignored). Afterwards [`MultiEnv::transition`]
    /// holds each one's step and [`MultiEnv::observation`] its observation.
    pub fn step(&mut self, actions: &[f32]) {
        let n = self.aircraft.len();
        let a = self.action_dim();
        assert_eq!(actions.len(), n * a, "actions buffer length");
        assert!(!self.done(), "step after the episode ended: reset first");
        // 1. Every aircraft flies its segment.
        for k in 0..n {
            self.positions_before[k] = self.aircraft[k].position();
            self.flights[k] = (self.outcome[k] == Outcome::Flying)
                .then(|| self.aircraft[k].fly(&actions[k * a..(k + 1) * a]));
        }
        // 2. The scripted intruders (constant velocity, the wind's drift).
        let dt = self.base.dynamics.dt_s as f32;
        let wind = self.base.dynamics.wind_mps;
        let calm = wind == [0.0, 0.0];
        let drift = Vector::new(wind[0] as f32, wind[1] as f32) * dt;
        let mut intruders_before = std::mem::take(&mut self.intruders_before);
        intruders_before.clear();
        intruders_before.extend(self.intruders.iter().map(|i| i.position));
        for i in &mut self.intruders {
            i.position += i.velocity * dt;
            if !calm {
                i.position += drift;
            }
        }
        // 3. Each is assessed against where everything else went.
        let mut now = std::mem::take(&mut self.now);
        now.clear();
        now.extend(self.aircraft.iter().map(|e| Intruder {
            position: e.position(),
            velocity: e.velocity(),
        }));
        self.steps += 1;
        let before = std::mem::take(&mut self.positions_before);
        for k in 0..n {
            let Some(flight) = self.flights[k] else {
                self.last[k] = None;
                continue;
            };
            self.traffic_of(k, &now, &before, &intruders_before);
            let d = self.obs_dim;
            let env = &mut self.aircraft[k];
            env.set_traffic(&self.traffic_before, &self.traffic, &self.traffic_control);
            let t = env.land(flight, &mut self.obs[k * d..(k + 1) * d]);
            self.last[k] = Some(t);
        }
        self.record_pairs(&before);
        self.positions_before = before;
        self.now = now;
        self.intruders_before = intruders_before;
        self.settle();
    }

    /// Pairwise closest approaches over the last step (from `before` to now) of the
    /// aircraft that flew it.
    fn record_pairs(&mut self, before: &[Vector]) {
        let sep = self.base.safety.separation_m as f32;
        for p in &mut self.pairs {
            let fly = |k: usize| self.outcome[k] == Outcome::Flying;
            if !fly(p.a) || !fly(p.b) {
                continue;
            }
            let (pa, pb) = (self.aircraft[p.a].position(), self.aircraft[p.b].position());
            // The relative motion is a segment; its distance to the origin is the closest
            // approach within the step (both move linearly).
            let ra = before[p.a] - before[p.b];
            let rb = pa - pb;
            let d = segment_origin_distance(ra, rb);
            p.min_separation_m = p.min_separation_m.min(d);
            p.conflict |= if sep > 0.0 { d < sep } else { d <= 0.0 };
        }
    }

    /// Who left the airspace after a step: the goal, a conflict (by `multi.conflict_ends`),
    /// the time limit, or no learner left.
    fn settle(&mut self) {
        let ends = self.base.multi_settings().conflict_ends;
        let n = self.aircraft.len();
        let any_conflict = (0..n).any(|k| self.last[k].is_some_and(|t| t.info.conflict));
        for k in 0..n {
            let Some(t) = &mut self.last[k] else { continue };
            let conflict_end = match ends {
                ConflictEnds::Nothing => false,
                ConflictEnds::Aircraft => t.info.conflict,
                ConflictEnds::Episode => any_conflict,
            };
            if t.info.goal_reached {
                t.terminated = true;
                self.outcome[k] = Outcome::Arrived;
            } else if conflict_end {
                t.terminated = true;
                self.outcome[k] = Outcome::Conflict;
            }
        }
        let learners_left = self.learners.iter().any(|&k| self.flying(k));
        if self.steps >= self.max_steps || !learners_left {
            for k in 0..n {
                if self.outcome[k] == Outcome::Flying {
                    self.outcome[k] = Outcome::Truncated;
                    if let Some(t) = &mut self.last[k] {
                        t.truncated = true;
                    }
                }
            }
        }
    }
}

/// Distance from the origin to the segment `a → b`.
fn segment_origin_distance(a: Vector, b: Vector) -> f32 {
    let ab = b - a;
    let len2 = ab.length_squared();
    if len2 < 1e-8 {
        return b.length();
    }
    let t = (-a.dot(ab) / len2).clamp(0.0, 1.0);
    (a + ab * t).length()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::Env;
    use crate::sim::scenario::multi::{AircraftSpec, Multi};
    use rand::{Rng, SeedableRng};

    fn builtin(name: &str) -> Scenario {
        crate::experiment::load(name, std::path::Path::new("no-such-dir"), &[])
            .unwrap()
            .scenario
            .as_ref()
            .clone()
    }

    /// `moving_stochastic` with one `[[aircraft]]` entry flying its `[start]` to its goal.
    fn one_learner() -> Scenario {
        let mut s = builtin("moving_stochastic");
        s.aircraft = vec![AircraftSpec {
            start: None,
            goal_m: None,
            control: Control::Learner,
        }];
        s.validate().unwrap();
        s
    }

    #[test]
    fn one_learner_flies_exactly_as_the_single_ownship() {
        let single = Arc::new(builtin("moving_stochastic"));
        let multi = Arc::new(one_learner());
        assert_eq!(multi.observation_dim(), single.observation_dim());
        let mut env = crate::sim::make_env(&single, 0);
        let mut menv = MultiEnv::new(multi, 0);
        let d = env.observation_dim();
        let mut obs = vec![0.0; d];
        let mut actions = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        let mut steps = 0;
        for episode in 0..12u64 {
            let seed = (episode % 3 == 0).then_some(1000 + episode);
            let info = env.reset(seed, &mut obs);
            let minfo = menv.reset(seed);
            assert_eq!(minfo[0], info);
            assert_eq!(menv.observation(0), &obs[..], "episode {episode} reset");
            loop {
                let a = [actions.random_range(-1.0f32..1.0)];
                let t = env.step(&a, &mut obs);
                menv.step(&a);
                let mt = menv.transition(0).unwrap();
                assert_eq!(*mt, t, "episode {episode} step {}", t.info.steps);
                assert_eq!(menv.observation(0), &obs[..]);
                steps += 1;
                if t.done() {
                    assert!(menv.done());
                    break;
                }
            }
        }
        assert!(steps > 1000, "{steps} steps compared");
    }

    /// Two aircraft nose to nose 2 km apart, each flying to the other's start.
    fn head_on() -> Scenario {
        let mut s = builtin("moving_stochastic");
        s.name = "multi_head_on".into();
        s.map.x_m = [0.0, 4000.0];
        s.map.y_m = [0.0, 4000.0];
        s.intruders.clear();
        s.spawn.min_intruder_distance_m = 0.0;
        let at = |x: f64| StartBox {
            x_m: [x, x],
            y_m: [2000.0, 2000.0],
        };
        s.aircraft = vec![
            AircraftSpec {
                start: Some(at(1000.0)),
                goal_m: Some([3000.0, 2000.0]),
                control: Control::Learner,
            },
            AircraftSpec {
                start: Some(at(3000.0)),
                goal_m: Some([1000.0, 2000.0]),
                control: Control::Learner,
            },
        ];
        s.multi = Some(Multi {
            learner_feature: true,
            ..Multi::default()
        });
        s.validate().unwrap();
        s
    }

    #[test]
    fn head_on_observations_and_rewards_by_hand() {
        let s = Arc::new(head_on());
        // s0 (5) + one slot of 7 + the learner feature.
        assert_eq!(s.observation_dim(), 13);
        let mut env = MultiEnv::new(s.clone(), 3);
        env.reset(Some(3));
        let o = &s.observation;
        let (gs, vs) = (o.goal_distance_scale_m as f32, o.velocity_scale_mps as f32);
        let (ps, ds) = (
            o.intruder_position_scale_m as f32,
            o.intruder_distance_scale_m as f32,
        );
        // One step straight on: each flies 20 m, 1,960 m apart, 1,980 m from its goal.
        env.step(&[0.0, 0.0]);
        for k in 0..2 {
            let obs = env.observation(k);
            let want = [
                1980.0 / gs,
                20.0 / vs,
                0.0,
                1980.0 / gs,
                0.0,
                // The other, straight ahead at 1,960 m, coming at 20 m/s: P, V, d, Vref.
                1960.0 / ps,
                0.0,
                -20.0 / vs,
                0.0,
                1960.0 / ds,
                40.0 / vs,
                0.0,
                1.0,
            ];
            for (i, (&got, &w)) in obs.iter().zip(&want).enumerate() {
                assert!(
                    (got - w).abs() < 1e-5,
                    "aircraft {k} obs[{i}]: {got} vs {w}"
                );
            }
            // Eq. (14) in 10 m px: scale·(−c_g·198 − c_0 + c_1·(atan(c_2·(196 − c_3)) − π/2)).
            let r = &s.reward;
            let want = r.scale
                * (-r.c_g * 198.0 - r.c_0
                    + r.c_1 * ((r.c_2 * (196.0 - r.c_3)).atan() - std::f64::consts::FRAC_PI_2));
            let t = env.transition(k).unwrap();
            assert!(
                (t.reward as f64 - want).abs() < 1e-5,
                "{} vs {want}",
                t.reward
            );
            assert!(!t.info.conflict && !t.terminated && !t.truncated);
        }
        // Straight on they meet at 2,000 m after 50 s: a conflict for both, one pair.
        for _ in 1..50 {
            env.step(&[0.0, 0.0]);
        }
        let p = env.pairs()[0];
        assert!(p.conflict && p.min_separation_m < 1.0, "{p:?}");
        assert!(env.transition(0).unwrap().info.conflict_steps > 0);
        assert!(env.transition(1).unwrap().info.conflict_steps > 0);
        // 800 m more and both are on their goal regions' edge (200 m): they leave.
        for _ in 50..90 {
            env.step(&[0.0, 0.0]);
        }
        assert!(env.done(), "after {} steps", env.steps());
        assert_eq!(env.outcome(0), Outcome::Arrived);
        assert_eq!(env.outcome(1), Outcome::Arrived);
        assert_eq!(env.steps(), 90);
    }

    #[test]
    fn the_global_state_by_hand() {
        let mut s = head_on();
        // The second aircraft flies to a goal 300 m ahead of it: it arrives after 5 s.
        s.aircraft[1].goal_m = Some([2700.0, 2000.0]);
        let s = Arc::new(s);
        assert_eq!(s.global_state_dim(), 14);
        let mut env = MultiEnv::new(s.clone(), 1);
        env.reset(Some(1));
        env.step(&[0.0, 0.0]);
        let mut state = vec![f32::NAN; 14];
        env.global_state(&mut state);
        // The map's centre (2,000, 2,000) m, half extents 2,000 m; speeds over 40 m/s (the
        // top of the speed range). After 1 s: at 1,020 m and 2,980 m, 20 m/s each way.
        let want = [
            -0.49, 0.0, 0.5, 0.0, 0.5, 0.0, 1.0, // aircraft 0, to (3,000, 2,000)
            0.49, 0.0, -0.5, 0.0, 0.35, 0.0, 1.0, // aircraft 1, to (2,700, 2,000)
        ];
        for (i, (&got, &w)) in state.iter().zip(&want).enumerate() {
            assert!((got - w).abs() < 1e-5, "state[{i}]: {got} vs {w}");
        }
        // Aircraft 1 arrives at 2,900 m (its goal region's edge) and leaves: at rest, 0.
        for _ in 1..5 {
            env.step(&[0.0, 0.0]);
        }
        assert_eq!(env.outcome(1), Outcome::Arrived);
        env.global_state(&mut state);
        let want = [
            -0.45, 0.0, 0.5, 0.0, 0.5, 0.0, 1.0, 0.45, 0.0, 0.0, 0.0, 0.35, 0.0, 0.0,
        ];
        for (i, (&got, &w)) in state.iter().zip(&want).enumerate() {
            assert!(
                (got - w).abs() < 1e-5,
                "state[{i}] after arrival: {got} vs {w}"
            );
        }
        // Cut by the time limit, an aircraft still reads as flying (what its row bootstraps
        // from).
        let mut s3 = head_on();
        s3.episode.max_steps = 3;
        let mut env = MultiEnv::new(Arc::new(s3), 1);
        env.reset(Some(1));
        for _ in 0..3 {
            env.step(&[0.0, 0.0]);
        }
        assert_eq!(env.outcome(0), Outcome::Truncated);
        env.global_state(&mut state);
        assert_eq!((state[6], state[13]), (1.0, 1.0), "{state:?}");
        assert!((state[2] - 0.5).abs() < 1e-6, "its velocity: {state:?}");
        // Scripted intruders follow the aircraft: position and velocity, scaled alike.
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments");
        let s = crate::experiment::load("multi_moving_mixed", &dir, &[])
            .unwrap()
            .scenario
            .clone();
        let mut env = MultiEnv::new(s.clone(), 2);
        env.reset(Some(2));
        env.step(&vec![0.0; s.aircraft.len() * s.action_dim()]);
        let mut state = vec![f32::NAN; s.global_state_dim()];
        env.global_state(&mut state);
        let (half_x, half_y) = (
            0.5 * (s.map.x_m[1] - s.map.x_m[0]),
            0.5 * (s.map.y_m[1] - s.map.y_m[0]),
        );
        let (cx, cy) = (s.map.x_m[0] + half_x, s.map.y_m[0] + half_y);
        let v_max = s.dynamics.speed_range_mps[1].max(s.dynamics.initial_speed_mps);
        let first = 7 * s.aircraft.len();
        assert_eq!(state.len(), first + 4 * s.intruders.len());
        for (i, it) in env.intruders().iter().enumerate() {
            let want = [
                (it.position.x as f64 - cx) / half_x,
                (it.position.y as f64 - cy) / half_y,
                it.velocity.x as f64 / v_max,
                it.velocity.y as f64 / v_max,
            ];
            for (j, w) in want.iter().enumerate() {
                let got = state[first + 4 * i + j] as f64;
                assert!((got - w).abs() < 1e-5, "intruder {i}[{j}]: {got} vs {w}");
            }
        }
    }

    #[test]
    fn a_restored_rollout_steps_as_the_original_bit_for_bit() {
        use crate::sim::multi_vec_env::MultiVecEnv;
        let mut s = head_on();
        // The second aircraft arrives after 5 s: its row is inactive when the state is taken.
        s.aircraft[1].goal_m = Some([2700.0, 2000.0]);
        let s = Arc::new(s);
        let mut a = MultiVecEnv::new(4, 11, &s);
        a.track_global_state();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
        let mut actions = vec![0.0f32; 4];
        let mut random = |actions: &mut Vec<f32>| {
            actions
                .iter_mut()
                .for_each(|x| *x = rng.random_range(-1.0..1.0))
        };
        let mut no_pilot =
            |_: usize, _: &MultiEnv, _: usize, _: &mut [f32]| unreachable!("every aircraft learns");
        // Straight on for 6 s: the second aircraft of each episode has arrived.
        for _ in 0..6 {
            a.step(&actions, &mut no_pilot);
        }
        assert!(a.active.contains(&false), "a row has left: {:?}", a.active);
        // (The trainer drains the finished flights every step.)
        assert_eq!(a.drain_finished().len(), 2);
        let state = a.state();
        // Another seed, other episodes: restored, it is the first one's.
        let mut b = MultiVecEnv::new(4, 99, &s);
        b.track_global_state();
        b.restore(&state).unwrap();
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.obs), bits(&b.obs));
        assert_eq!(bits(&a.states), bits(&b.states));
        let mut resets = 0;
        for step in 0..500 {
            random(&mut actions);
            a.step(&actions, &mut no_pilot);
            b.step(&actions, &mut no_pilot);
            assert_eq!(bits(&a.obs), bits(&b.obs), "step {step}");
            assert_eq!(bits(&a.rewards), bits(&b.rewards), "step {step}");
            assert_eq!(bits(&a.states), bits(&b.states), "step {step}");
            assert_eq!(a.terminated, b.terminated);
            assert_eq!(a.truncated, b.truncated);
            assert_eq!(a.active, b.active);
            let (fa, fb) = (a.drain_finished(), b.drain_finished());
            assert_eq!(fa, fb, "step {step}");
            resets += usize::from(fa.iter().any(|e| e.length >= 450));
        }
        assert!(
            resets > 0,
            "the episodes reached the time limit and began again"
        );
        // A state of another layout is refused.
        let mut c = MultiVecEnv::new(2, 1, &s);
        assert!(c.restore(&state).is_err());
    }

    #[test]
    fn an_aircraft_that_arrives_leaves_the_others_traffic() {
        let mut s = head_on();
        // The second aircraft flies to a goal 300 m ahead of it: it arrives after 5 s.
        s.aircraft[1].goal_m = Some([2700.0, 2000.0]);
        let s = Arc::new(s);
        let mut env = MultiEnv::new(s.clone(), 1);
        env.reset(Some(1));
        for _ in 0..5 {
            env.step(&[0.0, 0.0]);
        }
        assert_eq!(env.outcome(1), Outcome::Arrived);
        assert!(env.transition(1).unwrap().terminated);
        env.step(&[0.0, 0.0]);
        assert!(
            env.transition(1).is_none(),
            "no step for an aircraft that left"
        );
        // Aircraft 0's slot is empty now: the padding reads a hazard at rest far ahead.
        let far = (crate::sim::observation::ABSENT_SCALES * s.observation.intruder_position_scale_m)
            as f32;
        let obs = env.observation(0);
        assert!((obs[5] * s.observation.intruder_position_scale_m as f32 - far).abs() < 1e-2);
        assert_eq!(obs[12], 0.0, "an empty slot is no learner");
        assert_eq!(env.aircraft(0).intruders().len(), 0);
    }

    #[test]
    fn conflict_rules_end_the_aircraft_or_the_episode() {
        for (ends, both) in [
            (ConflictEnds::Aircraft, true),
            (ConflictEnds::Episode, true),
        ] {
            let mut s = head_on();
            s.multi.as_mut().unwrap().conflict_ends = ends;
            let mut env = MultiEnv::new(Arc::new(s), 1);
            env.reset(Some(1));
            while !env.done() {
                env.step(&[0.0, 0.0]);
            }
            assert_eq!(env.outcome(0), Outcome::Conflict, "{ends:?}");
            assert_eq!(env.outcome(1) == Outcome::Conflict, both, "{ends:?}");
            // Inside the separation 150 m means 1,850 m flown together: 47 steps.
            assert_eq!(env.steps(), 47, "{ends:?}");
        }
    }

    #[test]
    fn jittered_starts_and_goals_differ_per_episode_and_repeat_per_seed() {
        let mut s = head_on();
        s.multi.as_mut().unwrap().jitter_m = 100.0;
        s.validate().unwrap();
        let s = Arc::new(s);
        let starts = |seed: u64| {
            let mut env = MultiEnv::new(s.clone(), 0);
            env.reset(Some(seed));
            (0..2)
                .map(|k| (env.aircraft(k).start(), env.aircraft(k).goal()))
                .collect::<Vec<_>>()
        };
        assert_eq!(starts(5), starts(5));
        assert_ne!(starts(5), starts(6));
        for (start, goal) in starts(9) {
            assert!((start.y - 2000.0).abs() <= 100.0 && (goal.y - 2000.0).abs() <= 100.0);
        }
    }

    #[test]
    fn overlapping_starts_or_no_learner_are_refused() {
        let mut s = head_on();
        s.aircraft[1].start = Some(StartBox {
            x_m: [1100.0, 1100.0],
            y_m: [2000.0, 2000.0],
        });
        let e = s.validate().unwrap_err();
        assert_eq!(e.field, "aircraft[1].start");
        assert!(e.message.contains("within 100.0 m"), "{}", e.message);
        // Apart by 200 m, but a jitter of 50 m brings them to 100 m.
        let mut s = head_on();
        s.aircraft[1].start = Some(StartBox {
            x_m: [1200.0, 1200.0],
            y_m: [2000.0, 2000.0],
        });
        s.validate().unwrap();
        s.multi.as_mut().unwrap().jitter_m = 50.0;
        assert_eq!(s.validate().unwrap_err().field, "aircraft[1].start");
        let mut s = head_on();
        s.aircraft
            .iter_mut()
            .for_each(|a| a.control = Control::Orca);
        let e = s.validate().unwrap_err();
        assert_eq!(e.field, "aircraft");
        assert!(e.message.contains("learner"), "{}", e.message);
    }
}
