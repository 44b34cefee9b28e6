//! The UAS environment of the paper: a point-mass ownship flying to its goal among the
//! experiment's static obstacles and intruders, on a rapier2d world. The core dynamics never
//! truncate: the episode cap is the [`crate::sim::TimeLimit`] wrapper's job, as in Gymnasium.

use std::f32::consts::PI;
use std::sync::Arc;

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rapier2d::math::Vector;

use crate::sim::airspace::Airspace;
use crate::sim::env::{Env, StepInfo, Transition};
use crate::sim::observation::ObservationInput;
use crate::sim::reward::RewardInput;
use crate::sim::scenario::multi::Control;
use crate::sim::scenario::{IntruderOrder, Scenario, Start, Uncertainty};
use crate::sim::spawn;

/// ln √(2π), the Gaussian log-density's constant (the disturbance model's here, the
/// Gaussian policies' in `agents`).
pub const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_7;

/// An environment's episode state, exactly: what a checkpoint carries so that a resumed run
/// continues its episodes bit for bit. Floats are kept as their bits (a JSON round trip of a
/// float text is not guaranteed exact).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EnvState {
    rng: Pcg64Mcg,
    /// Start, position, heading, speed, the step info's distances, then each intruder's
    /// position and velocity.
    floats: Vec<u32>,
    /// Steps and conflict steps of the episode.
    counts: [u32; 2],
    /// Conflict now, goal reached.
    flags: [bool; 2],
    next_start: Option<[u32; 2]>,
    /// A randomised episode's drawn values, as f64 bits in draw order (a range two).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    episode_draws: Vec<u64>,
    /// A shuffled episode's intruder order (`observation.intruder_order`): the index in the
    /// unshuffled list of each intruder (empty: as listed).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    intruder_order: Vec<u32>,
}

/// One aircraft of a multi-agent episode, mid-episode: its [`EnvState`] (its traffic as the
/// intruders), its goal and who flies each of its traffic (f32 bits).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AircraftState {
    env: EnvState,
    goal: [u32; 2],
    traffic: Vec<Option<Control>>,
}

/// An intruder's state: constant velocity within an episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intruder {
    /// Position (m).
    pub position: Vector,
    /// Velocity (m/s).
    pub velocity: Vector,
}

/// The ownship's part of one step ([`UasEnv::fly`]): the segment it flew (from `before`
/// to `flown`, before any position noise) and its heading and speed changes.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Flight {
    before: Vector,
    flown: Vector,
    turn_deg: f64,
    speed_change_mps: f64,
}

/// One point-mass UAS flying to its goal among the experiment's obstacles and intruders.
#[derive(Clone)]
pub struct UasEnv {
    /// The scenario this episode flies: `base` itself, or its copy with the counts applied
    /// and (randomising) the distributions drawn.
    exp: Arc<Scenario>,
    /// The scenario as read.
    base: Arc<Scenario>,
    /// Whether resets draw the base's distributions ([`UasEnv::randomize`]).
    randomizing: bool,
    /// The curriculum's width (1: the distributions as written).
    width: f64,
    /// This episode's drawn values (empty: none drawn).
    episode_draws: Vec<crate::sim::scenario::random::Drawn>,
    /// This episode's intruder order, when shuffled: the index in the unshuffled list of
    /// each intruder (empty: as listed).
    intruder_order: Vec<u32>,
    airspace: Airspace,
    rng: Pcg64Mcg,
    goal: Vector,
    max_turn_rad: f32,
    obstacle_centers: Vec<Vector>,
    // Episode state.
    start: Vector,
    position: Vector,
    heading: f32,
    speed: f32,
    intruders: Vec<Intruder>,
    info: StepInfo,
    next_start: Option<Vector>,
    /// The draws queued for the next disturbances, and every standard normal drawn in this
    /// episode, in order.
    forced: std::collections::VecDeque<f64>,
    drawn: Vec<f64>,
    /// Quantiles in [0, 1] of the intruders' heading ranges that replace their reset draws
    /// ([`UasEnv::force_headings`]).
    forced_headings: Vec<f64>,
    /// For each intruder, who flies it: `None` scripted, else the aircraft's controller (a
    /// multi-agent scenario's traffic, [`UasEnv::set_traffic`]; empty: scripted only).
    traffic_control: Vec<Option<Control>>,
    /// Who flies this aircraft (`None`: the single ownship of a paper scenario).
    own_control: Option<Control>,
    /// Whether the observation carries the learner feature (`multi.learner_feature`).
    learner_feature: bool,
    // Scratch buffers, reused every step.
    intruder_pairs: Vec<(Vector, Vector)>,
    intruder_distances: Vec<f64>,
    intruders_before: Vec<Vector>,
}

/// `exp` with its intruders listed in `order`, a permutation of its list (entry k of the
/// result is entry `order[k]`; empty: unchanged).
fn reordered(mut exp: Scenario, order: &[u32]) -> Scenario {
    if !order.is_empty() {
        exp.intruders = order
            .iter()
            .map(|&k| exp.intruders[k as usize].clone())
            .collect();
    }
    exp
}

/// Whether `order` is empty or a permutation of `0..n` (a checkpoint's intruder order that
/// fits the scenario).
fn fits(order: &[u32], n: usize) -> bool {
    let mut seen = vec![false; n];
    order.is_empty()
        || order.len() == n
            && order.iter().all(|&k| {
                seen.get_mut(k as usize)
                    .is_some_and(|s| !std::mem::replace(s, true))
            })
}

/// Wraps an angle to (-π, π].
pub fn wrap_angle(a: f32) -> f32 {
    let mut a = a % (2.0 * PI);
    if a <= -PI {
        a += 2.0 * PI;
    } else if a > PI {
        a -= 2.0 * PI;
    }
    a
}

fn v2(p: [f64; 2]) -> Vector {
    Vector::new(p[0] as f32, p[1] as f32)
}

impl UasEnv {
    /// The episode state ([`EnvState`]).
    pub fn state(&self) -> EnvState {
        let v = |p: Vector| [p.x.to_bits(), p.y.to_bits()];
        let i = &self.info;
        let mut floats: Vec<u32> = [v(self.start), v(self.position)].concat();
        floats.extend(
            [
                self.heading,
                self.speed,
                i.goal_distance_m,
                i.separation_m,
                i.min_separation_m,
                i.path_length_m,
            ]
            .map(f32::to_bits),
        );
        for o in &self.intruders {
            floats.extend(v(o.position));
            floats.extend(v(o.velocity));
        }
        EnvState {
            rng: self.rng.clone(),
            floats,
            counts: [i.steps, i.conflict_steps],
            flags: [i.conflict, i.goal_reached],
            next_start: self.next_start.map(v),
            episode_draws: self
                .episode_draws
                .iter()
                .flat_map(|d| match d {
                    crate::sim::scenario::random::Drawn::Value(x) => vec![x.to_bits()],
                    crate::sim::scenario::random::Drawn::Range(r) => {
                        vec![r[0].to_bits(), r[1].to_bits()]
                    }
                })
                .collect(),
            intruder_order: self.intruder_order.clone(),
        }
    }

    /// Puts back a state taken by [`UasEnv::state`] from an environment of the same
    /// experiment; an error when its intruder count differs.
    pub fn restore(&mut self, s: &EnvState) -> Result<(), String> {
        self.restore_with(s, None)
    }

    /// A multi-agent aircraft's state: [`UasEnv::state`] (its traffic as the intruders),
    /// its goal and its traffic's controllers.
    pub(crate) fn aircraft_state(&self) -> AircraftState {
        AircraftState {
            env: self.state(),
            goal: [self.goal.x.to_bits(), self.goal.y.to_bits()],
            traffic: self.traffic_control.clone(),
        }
    }

    /// Puts back a state taken by [`UasEnv::aircraft_state`] (its traffic of any size).
    pub(crate) fn restore_aircraft(&mut self, s: &AircraftState) -> Result<(), String> {
        let n = s.traffic.len();
        self.restore_with(&s.env, Some(n))?;
        self.goal = Vector::new(f32::from_bits(s.goal[0]), f32::from_bits(s.goal[1]));
        let traffic = std::mem::take(&mut self.intruders);
        self.set_traffic_now(&traffic, &s.traffic);
        Ok(())
    }

    /// [`UasEnv::restore`] with `traffic` intruders (a multi-agent aircraft's), or the
    /// experiment's.
    fn restore_with(&mut self, s: &EnvState, traffic: Option<usize>) -> Result<(), String> {
        const OWN: usize = 10;
        if !s.episode_draws.is_empty() || !s.intruder_order.is_empty() {
            let exp = if s.episode_draws.is_empty() {
                self.base.nominal_episode()
            } else {
                let bits: Vec<f64> = s.episode_draws.iter().map(|&b| f64::from_bits(b)).collect();
                let (exp, draws) = crate::sim::scenario::random::episode_from(&self.base, &bits)?;
                self.episode_draws = draws;
                exp
            };
            if !fits(&s.intruder_order, exp.intruders.len()) {
                return Err(
                    "the environment state's intruder order does not fit the scenario".into(),
                );
            }
            let exp = reordered(exp, &s.intruder_order);
            self.intruder_order = s.intruder_order.clone();
            self.fly_scenario(exp);
        }
        let n = traffic.unwrap_or(self.exp.intruders.len());
        if s.floats.len() != OWN + 4 * n {
            return Err(format!(
                "environment state of {} values, this experiment's has {}",
                s.floats.len(),
                OWN + 4 * n
            ));
        }
        let f = |k: usize| f32::from_bits(s.floats[k]);
        let v = |k: usize| Vector::new(f(k), f(k + 1));
        self.rng = s.rng.clone();
        self.start = v(0);
        self.position = v(2);
        self.heading = f(4);
        self.speed = f(5);
        self.info.goal_distance_m = f(6);
        self.info.separation_m = f(7);
        self.info.min_separation_m = f(8);
        self.info.path_length_m = f(9);
        [self.info.steps, self.info.conflict_steps] = s.counts;
        [self.info.conflict, self.info.goal_reached] = s.flags;
        self.intruders = (0..n)
            .map(|j| Intruder {
                position: v(OWN + 4 * j),
                velocity: v(OWN + 4 * j + 2),
            })
            .collect();
        self.next_start = s
            .next_start
            .map(|[x, y]| Vector::new(f32::from_bits(x), f32::from_bits(y)));
        Ok(())
    }
}

impl UasEnv {
    /// A new environment seeded with `seed`; call `reset` before stepping.
    pub fn new(base: Arc<Scenario>, seed: u64) -> Self {
        let exp = if base.varies() {
            Arc::new(base.nominal_episode())
        } else {
            base.clone()
        };
        let airspace = Airspace::new(&exp);
        let obstacle_centers = (0..airspace.obstacle_count())
            .map(|i| airspace.obstacle_center(i))
            .collect();
        let goal = v2(exp.goal.position_m);
        let max_turn_rad = (exp.dynamics.max_turn_deg as f32).to_radians();
        let n = exp.intruders.len();
        UasEnv {
            airspace,
            rng: Pcg64Mcg::seed_from_u64(seed),
            goal,
            max_turn_rad,
            obstacle_centers,
            start: Vector::ZERO,
            position: Vector::ZERO,
            heading: 0.0,
            speed: exp.dynamics.initial_speed_mps as f32,
            intruders: Vec::with_capacity(n),
            info: StepInfo::default(),
            next_start: None,
            forced: std::collections::VecDeque::new(),
            forced_headings: Vec::new(),
            drawn: Vec::new(),
            traffic_control: Vec::new(),
            own_control: None,
            learner_feature: exp.is_multi() && exp.multi_settings().learner_feature,
            intruder_pairs: Vec::with_capacity(n),
            intruder_distances: Vec::with_capacity(n),
            intruders_before: Vec::with_capacity(n),
            exp,
            base,
            randomizing: false,
            width: 1.0,
            episode_draws: Vec::new(),
            intruder_order: Vec::new(),
        }
    }

    /// Whether the following resets draw the scenario's distributions (training turns it
    /// on; the validation and test protocols fly the nominal scenario unless
    /// `evaluation.randomized`). A scenario without distributions draws nothing either way.
    pub fn randomize(&mut self, on: bool) {
        self.randomizing = on;
    }

    /// Tells the environment how far training has come (steps over the budget, in [0, 1]):
    /// the curriculum's width from the next reset on (none: 1).
    pub fn set_training_progress(&mut self, p: f64) {
        self.width = self.base.curriculum.map_or(1.0, |c| c.width_at(p));
    }

    /// The scenario as read (this episode's is [`UasEnv::scenario`]).
    pub fn base_scenario(&self) -> &Arc<Scenario> {
        &self.base
    }

    /// Flies `exp` from the next step on: the caches that depend on it rebuilt.
    fn fly_scenario(&mut self, exp: Scenario) {
        self.airspace = Airspace::new(&exp);
        self.obstacle_centers = (0..self.airspace.obstacle_count())
            .map(|i| self.airspace.obstacle_center(i))
            .collect();
        self.goal = v2(exp.goal.position_m);
        self.exp = Arc::new(exp);
    }

    /// The environment's generator: a multi-agent scenario draws its episode (every start,
    /// goal and intruder) from its first aircraft's, so that one aircraft flies exactly as
    /// the single ownship.
    pub(crate) fn rng_mut(&mut self) -> &mut Pcg64Mcg {
        &mut self.rng
    }

    /// Reseeds the generator (Gymnasium's `reset(seed=…)` without the reset).
    pub(crate) fn reseed(&mut self, seed: u64) {
        self.rng = Pcg64Mcg::seed_from_u64(seed);
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.exp
    }
    /// The rapier world.
    pub fn airspace(&self) -> &Airspace {
        &self.airspace
    }
    /// Ownship position (m).
    pub fn position(&self) -> Vector {
        self.position
    }
    /// Where the episode started (m).
    pub fn start(&self) -> Vector {
        self.start
    }
    /// Heading from +x, counter-clockwise, radians in (-π, π].
    pub fn heading(&self) -> f32 {
        self.heading
    }
    /// Ownship speed (m/s).
    pub fn speed(&self) -> f32 {
        self.speed
    }
    /// Ownship velocity (m/s).
    pub fn velocity(&self) -> Vector {
        self.speed * Vector::new(self.heading.cos(), self.heading.sin())
    }
    /// Goal position (m).
    pub fn goal(&self) -> Vector {
        self.goal
    }
    /// The intruders' current states.
    pub fn intruders(&self) -> &[Intruder] {
        &self.intruders
    }
    /// Diagnostics of the current state.
    pub fn info(&self) -> &StepInfo {
        &self.info
    }
    /// Largest heading change per step, radians.
    pub fn max_turn_rad(&self) -> f32 {
        self.max_turn_rad
    }

    /// The next `reset` starts the ownship here instead of drawing from `[start]`
    /// (evaluation protocols use it for the paper's boundary starts).
    pub fn set_next_start(&mut self, start: Option<Vector>) {
        self.next_start = start;
    }

    /// The action component that turns by `delta_rad` (clipped to the turn limit).
    pub fn heading_action(&self, delta_rad: f32) -> f32 {
        (delta_rad / self.max_turn_rad).clamp(-1.0, 1.0)
    }

    /// The action component that commands `speed_mps` (clipped to the speed range).
    pub fn speed_action(&self, speed_mps: f32) -> f32 {
        let [lo, hi] = self.exp.dynamics.speed_range_mps;
        (2.0 * (speed_mps - lo as f32) / (hi - lo) as f32 - 1.0).clamp(-1.0, 1.0)
    }

    fn draw_start(&mut self) -> Vector {
        let map = &self.exp.map;
        match self.exp.start {
            Start::Boundary { grid_m } => {
                let edge = self.rng.random_range(0..4u8);
                let (lo, hi) = if edge < 2 {
                    (map.x_m[0], map.x_m[1])
                } else {
                    (map.y_m[0], map.y_m[1])
                };
                let cells = ((hi - lo) / grid_m).floor() as u32;
                let along = lo + grid_m * self.rng.random_range(0..=cells) as f64;
                let p = match edge {
                    0 => [along, map.y_m[0]],
                    1 => [along, map.y_m[1]],
                    2 => [map.x_m[0], along],
                    _ => [map.x_m[1], along],
                };
                v2(p)
            }
            Start::Box { x_m, y_m } => {
                let x = spawn::uniform(&mut self.rng, x_m);
                let y = spawn::uniform(&mut self.rng, y_m);
                v2([x, y])
            }
        }
    }

    /// Draws the intruders for the current start under the spawn rule
    /// ([`crate::sim::spawn`]); `false` when some intruder's box admits no origin for it.
    fn draw_intruders(&mut self) -> bool {
        self.intruders.clear();
        let min_d = self.exp.spawn.min_intruder_distance_m as f32;
        for spec in self.exp.intruders.iter() {
            let Some(position) = spawn::origin(
                &mut self.rng,
                spec,
                self.start,
                self.goal,
                min_d,
                spawn::ORIGIN_TRIES,
            ) else {
                return false;
            };
            let mut heading = spawn::uniform(&mut self.rng, spec.heading_deg);
            if let Some(&u) = self.forced_headings.get(self.intruders.len()) {
                // The draw above is still taken: the rest of the episode's stream is the same.
                let [lo, hi] = spec.heading_deg;
                heading = lo + (hi - lo) * u;
            }
            let heading = (heading as f32).to_radians();
            let velocity = spec.speed_mps as f32 * Vector::new(heading.cos(), heading.sin());
            self.intruders.push(Intruder { position, velocity });
        }
        true
    }

    /// The episode's start and intruders: only configurations that obey the spawn rule (the
    /// start is drawn again while an intruder cannot be placed; a fixed start cannot be).
    fn draw_episode(&mut self) {
        let fixed = self.next_start.take();
        for _ in 0..spawn::START_REDRAWS {
            self.start = match fixed {
                Some(p) => p,
                None => self.draw_start(),
            };
            if self.draw_intruders() || fixed.is_some() {
                break;
            }
        }
        self.airspace
            .set_intruder_positions(self.intruders.iter().map(|i| i.position));
    }

    /// The episode's first state from the drawn start, goal and intruders: heading at the
    /// goal, the reset speed, the initial assessment and observation.
    fn begin(&mut self, obs: &mut [f32]) -> StepInfo {
        self.position = self.start;
        // Initial heading: pointing at the goal (experiments/README.md, "Shared dynamics").
        let to_goal = self.goal - self.position;
        self.heading = to_goal.y.atan2(to_goal.x);
        self.speed = self.exp.dynamics.initial_speed_mps as f32;
        self.info = StepInfo::default();
        self.drawn.clear();
        let start = self.start;
        let here: Vec<Vector> = self.intruders.iter().map(|i| i.position).collect();
        self.assess(start, start, &here);
        // The initial state is not a step: a start inside a zone is reported by
        // `min_separation_m`, not counted as a conflict step.
        self.info.conflict_steps = 0;
        self.observe(obs);
        self.info
    }

    /// Starts an episode of one aircraft of a multi-agent scenario at `start` for `goal`
    /// among `traffic` (the scripted intruders, then the other aircraft; `learner[j]`:
    /// whether traffic `j` is a learning aircraft) — what [`Env::reset`] does after its
    /// draws, with the draws made by [`crate::sim::multi_env::MultiEnv`].
    pub(crate) fn begin_at(
        &mut self,
        start: Vector,
        goal: Vector,
        traffic: &[Intruder],
        control: &[Option<Control>],
        obs: &mut [f32],
    ) -> StepInfo {
        self.start = start;
        self.goal = goal;
        self.next_start = None;
        self.set_traffic_now(traffic, control);
        self.begin(obs)
    }

    /// Makes this the aircraft flown by `control` in a multi-agent scenario.
    pub(crate) fn set_control(&mut self, control: Control) {
        self.own_control = Some(control);
    }

    /// Who flies this aircraft (`None`: the single ownship of a paper scenario).
    pub fn control(&self) -> Option<Control> {
        self.own_control
    }

    /// Who flies intruder `j`: `None` for a scripted intruder, else the aircraft's
    /// controller (a multi-agent scenario's traffic).
    pub fn traffic_control(&self, j: usize) -> Option<Control> {
        self.traffic_control.get(j).copied().flatten()
    }

    /// Whether intruder `j` is an aircraft flown by the same controller as this one (and so
    /// avoids as this one does): what a reciprocal method such as ORCA shares the avoidance
    /// with. Scripted intruders and the single ownship's hazards never reciprocate.
    pub fn reciprocates(&self, j: usize) -> bool {
        match (self.own_control, self.traffic_control(j)) {
            (Some(me), Some(them)) => me == them || them == Control::Orca,
            _ => false,
        }
    }

    /// The hazards that moved around this aircraft in a multi-agent step: where each was
    /// before the step (`before[j]`) and is now (`traffic[j]`); then [`UasEnv::land`].
    pub(crate) fn set_traffic(
        &mut self,
        before: &[Vector],
        traffic: &[Intruder],
        control: &[Option<Control>],
    ) {
        self.intruders_before.clear();
        self.intruders_before.extend_from_slice(before);
        self.set_traffic_now(traffic, control);
    }

    fn set_traffic_now(&mut self, traffic: &[Intruder], control: &[Option<Control>]) {
        self.intruders.clear();
        self.intruders.extend_from_slice(traffic);
        self.traffic_control.clear();
        self.traffic_control.extend_from_slice(control);
        self.airspace.ensure_intruders(traffic.len());
        self.airspace
            .set_intruder_positions(self.intruders.iter().map(|i| i.position));
    }

    /// Distances, conflict, paid-conflict and goal flags after a step flown along `before →
    /// flown` (the commanded motion; the intruders from `intruders_before`) that ended at
    /// `self.position` (= `flown` unless position noise moved it). The conflict is within the
    /// separation standard (what the protocols count); the paid one within the reward's
    /// conflict radius ([`crate::sim::scenario::Reward::paid_radius_m`]), the same flag
    /// unless `reward.conflict_radius_m` widens it. Conflicts and the minimum
    /// separation are taken over the whole flown segment and at the final position — a noise
    /// jump is a position error, not a flight through what lies between; the reward's
    /// distances are those of the final state. At reset nothing has moved.
    fn assess(
        &mut self,
        before: Vector,
        flown: Vector,
        intruders_before: &[Vector],
    ) -> (bool, bool, bool) {
        let p = self.position;
        let sep = self.exp.safety.separation_m as f32;
        let paid_r = self.exp.reward.paid_radius_m(self.exp.safety.separation_m) as f32;
        let within = |d: f32, r: f32| if r > 0.0 { d < r } else { d <= 0.0 };
        let step_len = (flown - before).length();
        let jumped = flown != p;
        let mut nearest_now = f32::INFINITY;
        let mut path_min = f32::INFINITY;
        let mut conflict = false;
        let mut paid = false;
        for i in 0..self.airspace.obstacle_count() {
            let d = self.airspace.obstacle_distance(i, p);
            nearest_now = nearest_now.min(d);
            let d_flown = if jumped {
                self.airspace.obstacle_distance(i, flown)
            } else {
                d
            };
            // Every point of the segment is within `step_len` of its end: the exact swept
            // query is needed only when the segment might dip below the standard or the minimum.
            let bound = sep
                .max(paid_r)
                .max(self.info.min_separation_m.min(path_min));
            let swept = if d_flown - step_len < bound || (sep == 0.0 && d_flown - step_len <= 0.0) {
                self.airspace.obstacle_path_distance(i, before, flown)
            } else {
                d_flown
            };
            let closest = swept.min(d);
            path_min = path_min.min(closest);
            // With a zero standard the conflict is touching or entering the obstacle.
            conflict |= within(closest, sep);
            paid |= within(closest, paid_r);
        }
        self.intruder_distances.clear();
        let zone = self.airspace.zone_radius();
        // The relative segment's distance to the origin is at least its end's distance less
        // its length: when that clears both the zone and the minimum so far (with a metre to
        // spare for rounding), the exact query could change neither.
        let min_so_far = self.info.min_separation_m.min(path_min);
        for (j, &was) in intruders_before.iter().enumerate() {
            let now = self.airspace.intruder_position(j);
            let d = (now - p).length();
            nearest_now = nearest_now.min(d);
            self.intruder_distances.push(d as f64);
            let (end, start) = (flown - now, before - was);
            let lower = end.length() - (end - start).length();
            let closest = if lower > zone.max(paid_r).max(min_so_far) + 1.0 {
                d
            } else {
                self.airspace
                    .intruder_path_distance(j, before, flown, was)
                    .min(d)
            };
            path_min = path_min.min(closest);
            // A conflict step ends inside the zone, or passes through it between the samples
            // (entering and leaving within the step). A step that starts inside and ends
            // outside — the ownship leaving — is the visit the previous step already counted.
            let started = (was - before).length();
            conflict |= d < zone || (started >= zone && closest < zone);
            paid |= d < paid_r || (started >= paid_r && closest < paid_r);
        }
        // A step that starts inside the paid radius, cuts through the zone and ends beyond
        // the radius is counted (it entered the zone) and so paid too.
        paid |= conflict;
        let dg = (self.goal - p).length();
        let goal = dg <= self.exp.goal.radius_m as f32;
        let info = &mut self.info;
        info.goal_distance_m = dg;
        info.separation_m = nearest_now;
        info.min_separation_m = info.min_separation_m.min(path_min);
        info.conflict = conflict;
        info.conflict_steps += conflict as u32;
        info.goal_reached = goal;
        (conflict, paid, goal)
    }

    /// One disturbance component `σ·z` — z a queued draw ([`UasEnv::force_draws`]), else
    /// standard normal from the episode's generator — and its log-density under the model,
    /// `log N(σz; 0, σ²) = −z²/2 − ln σ − ln √(2π)`, added to the episode's log-likelihood.
    fn disturbance_draw(&mut self, sigma: f64) -> f64 {
        use rand_distr::{Distribution, StandardNormal};
        let z = match self.forced.pop_front() {
            Some(z) => z,
            None => StandardNormal.sample(&mut self.rng),
        };
        self.info.log_likelihood += -0.5 * z * z - sigma.ln() - LN_SQRT_2PI;
        self.drawn.push(z);
        sigma * z
    }

    /// The next disturbance draws take these standard normals, in order, before the
    /// generator's (replacing any still queued; a `reset` keeps them, so an episode can be
    /// replayed from its draws: queue them, then reset and fly).
    pub fn force_draws(&mut self, z: &[f64]) {
        self.forced.clear();
        self.forced.extend(z.iter().copied());
    }

    /// Every following reset takes intruder k's heading at quantile `u[k]` of its range
    /// (`lo + (hi − lo)·u`) instead of drawing it (intruders past `u`'s end draw theirs);
    /// an empty slice restores the draws. A stress search chooses reset draws this way.
    pub fn force_headings(&mut self, u: &[f64]) {
        self.forced_headings.clear();
        self.forced_headings.extend_from_slice(u);
    }

    /// The standard normals drawn in this episode so far, in order (draw k of step t is
    /// `t·per_step + k`: the same components every step).
    pub fn drawn(&self) -> &[f64] {
        &self.drawn
    }

    /// Disturbance draws per step: 2 for the ownship's position when its σ > 0, then per
    /// intruder 1 for the heading and 1 for the speed where their σ > 0.
    pub fn draws_per_step(&self) -> usize {
        let d = &self.exp.disturbance;
        let own = if d.ownship_position_sd_m > 0.0 { 2 } else { 0 };
        let each = usize::from(d.intruder_heading_sd_deg > 0.0)
            + usize::from(d.intruder_speed_sd_mps > 0.0);
        own + each * self.exp.intruders.len()
    }

    fn observe(&mut self, obs: &mut [f32]) {
        self.intruder_pairs.clear();
        self.intruder_pairs
            .extend(self.intruders.iter().map(|i| (i.position, i.velocity)));
        let input = ObservationInput {
            position: self.position,
            velocity: self.velocity(),
            heading_dir: Vector::new(self.heading.cos(), self.heading.sin()),
            goal: self.goal,
            obstacle_centers: &self.obstacle_centers,
            intruders: &self.intruder_pairs,
            learner: self.learner_feature.then_some(&self.traffic_control[..]),
        };
        self.exp.observation.write(&input, obs);
    }
}

impl Env for UasEnv {
    fn observation_dim(&self) -> usize {
        self.base.observation_dim()
    }

    fn action_dim(&self) -> usize {
        self.exp.action_dim()
    }

    fn unwrapped(&self) -> &UasEnv {
        self
    }

    fn unwrapped_mut(&mut self) -> &mut UasEnv {
        self
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> StepInfo {
        if let Some(s) = seed {
            self.rng = Pcg64Mcg::seed_from_u64(s);
        }
        let shuffle =
            self.randomizing && self.base.observation.intruder_order == IntruderOrder::Shuffled;
        if self.randomizing && !self.base.randomize.is_empty() || shuffle {
            // Domain randomisation: this episode's world, drawn first from its generator,
            // then (shuffled) the order of its intruders.
            let exp = if self.base.randomize.is_empty() {
                self.base.nominal_episode()
            } else {
                let (exp, draws) =
                    crate::sim::scenario::random::episode(&self.base, &mut self.rng, self.width);
                self.episode_draws = draws;
                exp
            };
            let exp = if shuffle {
                let mut order: Vec<u32> = (0..exp.intruders.len() as u32).collect();
                order.shuffle(&mut self.rng);
                let exp = reordered(exp, &order);
                self.intruder_order = order;
                exp
            } else {
                exp
            };
            self.fly_scenario(exp);
        }
        self.draw_episode();
        self.begin(obs)
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Transition {
        let flight = self.fly(action);
        self.move_intruders();
        self.land(flight, obs)
    }
}

impl UasEnv {
    /// The ownship's part of a step (paper eqs. 10, 12, the wind, the position noise of
    /// §4.1.3): heading, speed and position updated, the step counted. The hazards' part
    /// follows ([`UasEnv::land`]).
    pub(crate) fn fly(&mut self, action: &[f32]) -> Flight {
        let d = &self.exp.dynamics;
        let dt = d.dt_s as f32;
        // Paper eq. (10): ψ(t+1) = ψ(t) + a_h, a_h ∈ [-30°, 30°].
        let a_h = action[0].clamp(-1.0, 1.0) * self.max_turn_rad;
        self.heading = wrap_angle(self.heading + a_h);
        // Paper eq. (12): v(t+1) = a_v, a_v ∈ [0, 40] m/s, held for the step.
        let speed_before = self.speed;
        if d.speed_control {
            let [lo, hi] = d.speed_range_mps;
            let u = (action[1].clamp(-1.0, 1.0) + 1.0) * 0.5;
            self.speed = (lo + (hi - lo) * u as f64) as f32;
        }
        let turn_deg = (a_h as f64).abs().to_degrees();
        let speed_change_mps = (self.speed - speed_before).abs() as f64;
        let before = self.position;
        let mut flown = before + self.velocity() * dt;
        let wind = d.wind_mps;
        let calm = wind == [0.0, 0.0];
        let drift = Vector::new(wind[0] as f32, wind[1] as f32) * dt;
        if !calm {
            flown += drift;
        }
        let sd = self.exp.disturbance;
        if sd.ownship_position_sd_m > 0.0 {
            let sigma = sd.ownship_position_sd_m;
            let dx = self.disturbance_draw(sigma);
            let dy = self.disturbance_draw(sigma);
            flown += Vector::new(dx as f32, dy as f32);
        }
        let map = &self.exp.map;
        let clamp = |mut q: Vector| {
            if map.clamp {
                q.x = q.x.clamp(map.x_m[0] as f32, map.x_m[1] as f32);
                q.y = q.y.clamp(map.y_m[0] as f32, map.y_m[1] as f32);
            }
            q
        };
        let flown = clamp(flown);
        let mut next = flown;
        // Paper §4.1.3: with probability p the next position is a uniform point on the ring.
        if let Uncertainty::PositionRing {
            probability,
            radius_m,
        } = self.exp.uncertainty
            && self.rng.random::<f64>() < probability
        {
            let theta = self.rng.random::<f32>() * 2.0 * PI;
            next = clamp(flown + radius_m as f32 * Vector::new(theta.cos(), theta.sin()));
        }
        self.position = next;
        self.info.path_length_m += (next - before).length();
        self.info.steps += 1;
        Flight {
            before,
            flown,
            turn_deg,
            speed_change_mps,
        }
    }

    /// The scripted intruders' step: the disturbance's heading and speed changes, constant
    /// velocity for `dt` with the wind's drift.
    fn move_intruders(&mut self) {
        let sd = self.exp.disturbance;
        let dt = self.exp.dynamics.dt_s as f32;
        let wind = self.exp.dynamics.wind_mps;
        let calm = wind == [0.0, 0.0];
        let drift = Vector::new(wind[0] as f32, wind[1] as f32) * dt;
        self.intruders_before.clear();
        let (sd_h, sd_v) = (sd.intruder_heading_sd_deg, sd.intruder_speed_sd_mps);
        for j in 0..self.intruders.len() {
            if sd_h > 0.0 || sd_v > 0.0 {
                let turn = if sd_h > 0.0 {
                    self.disturbance_draw(sd_h.to_radians())
                } else {
                    0.0
                };
                let dv = if sd_v > 0.0 {
                    self.disturbance_draw(sd_v)
                } else {
                    0.0
                };
                let v = self.intruders[j].velocity;
                let heading = v.y.atan2(v.x) + turn as f32;
                let speed = (v.length() + dv as f32).max(0.0);
                self.intruders[j].velocity = speed * Vector::new(heading.cos(), heading.sin());
            }
            let i = &mut self.intruders[j];
            self.intruders_before.push(i.position);
            i.position += i.velocity * dt;
            if !calm {
                i.position += drift;
            }
        }
        self.airspace
            .set_intruder_positions(self.intruders.iter().map(|i| i.position));
    }

    /// The rest of a step once every hazard has moved: the conflict and distances over the
    /// flown segment, the reward (paper eqs. 13–14), the observation.
    pub(crate) fn land(&mut self, flight: Flight, obs: &mut [f32]) -> Transition {
        let Flight {
            before,
            flown,
            turn_deg,
            speed_change_mps,
        } = flight;
        let intruders_before = std::mem::take(&mut self.intruders_before);
        let (conflict, paid, goal) = self.assess(before, flown, &intruders_before);
        self.intruders_before = intruders_before;
        let reward = self.exp.reward.step(RewardInput {
            goal_distance_m: self.info.goal_distance_m as f64,
            intruder_distances_m: &self.intruder_distances,
            conflict: paid,
            goal,
            turn_deg,
            speed_change_mps,
        });
        let terminated = goal || (conflict && self.exp.safety.conflict_terminates);
        self.observe(obs);
        Transition {
            reward: reward as f32,
            terminated,
            truncated: false,
            info: self.info,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::fits;

    #[test]
    fn a_checkpoints_intruder_order_fits_only_as_a_permutation() {
        assert!(fits(&[], 3), "as listed");
        assert!(fits(&[2, 0, 1], 3));
        assert!(!fits(&[0, 1], 3), "too short");
        assert!(!fits(&[0, 1, 2, 3], 3), "too long");
        assert!(!fits(&[0, 0, 1], 3), "a repeat");
        assert!(!fits(&[0, 1, 3], 3), "out of range");
    }
}
