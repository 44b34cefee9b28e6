//! The intruder spawn rule of the authors' intruder environment: an intruder's origin is
//! drawn uniformly from its box, and redrawn while it lies closer than
//! `spawn.min_intruder_distance_m` to the ownship's start or to the goal.
//!
//! Every kept draw obeys the rule. When an intruder's box has no such point for the drawn
//! start (none found in [`ORIGIN_TRIES`] draws), the start is drawn again, and the intruders
//! with it: episodes are sampled from the feasible configurations only. An experiment whose
//! rule can (almost) never be met is refused by validation ([`check`]).

use rand::Rng;
use rand_pcg::Pcg64Mcg;
use rapier2d::math::Vector;

use crate::sim::scenario::{IntruderSpec, Scenario, Start};

/// Draws of one intruder's origin before its box counts as infeasible for the start.
pub const ORIGIN_TRIES: usize = 10_000;

/// Start redraws before an episode keeps an infeasible configuration; validation makes
/// this unreachable in practice (it requires feasible configurations among a few hundred
/// starts, so 100,000 infeasible starts in a row have a probability below 1e-100).
pub const START_REDRAWS: usize = 100_000;

/// Uniform in `[range[0], range[1])`.
pub fn uniform(rng: &mut Pcg64Mcg, range: [f64; 2]) -> f64 {
    range[0] + (range[1] - range[0]) * rng.random::<f64>()
}

/// A uniform origin in `spec`'s box at least `min_d` from `start` and `goal`, within
/// `tries` draws.
pub fn origin(
    rng: &mut Pcg64Mcg,
    spec: &IntruderSpec,
    start: Vector,
    goal: Vector,
    min_d: f32,
    tries: usize,
) -> Option<Vector> {
    origin_clear_of(rng, spec, &[start, goal], min_d, tries)
}

/// A uniform origin in `spec`'s box at least `min_d` from every point of `avoid` (a
/// multi-agent episode's starts and goals), within `tries` draws.
pub fn origin_clear_of(
    rng: &mut Pcg64Mcg,
    spec: &IntruderSpec,
    avoid: &[Vector],
    min_d: f32,
    tries: usize,
) -> Option<Vector> {
    for _ in 0..tries.max(1) {
        let p = Vector::new(uniform(rng, spec.x_m) as f32, uniform(rng, spec.y_m) as f32);
        if min_d <= 0.0 || avoid.iter().all(|&q| p.distance(q) >= min_d) {
            return Some(p);
        }
    }
    None
}

/// Validation of the rule: among 256 starts drawn from the experiment's start rule (fixed
/// seed), at least one must admit an origin for every intruder (2,000 draws each). `Err`
/// carries the message.
pub fn check(exp: &Scenario) -> Result<(), String> {
    use rand::SeedableRng;
    let min_d = exp.spawn.min_intruder_distance_m as f32;
    if min_d <= 0.0 || exp.intruders.is_empty() {
        return Ok(());
    }
    let mut rng = Pcg64Mcg::seed_from_u64(0x59A3_0000);
    let goal = Vector::new(exp.goal.position_m[0] as f32, exp.goal.position_m[1] as f32);
    let starts = 256;
    if exp.is_multi() {
        return check_multi(exp, &mut rng, min_d, starts);
    }
    for _ in 0..starts {
        let start = match &exp.start {
            Start::Box { x_m, y_m } => Vector::new(
                uniform(&mut rng, *x_m) as f32,
                uniform(&mut rng, *y_m) as f32,
            ),
            Start::Boundary { .. } => {
                let (x, y) = (exp.map.x_m, exp.map.y_m);
                let s = uniform(&mut rng, [0.0, 1.0]);
                match rng.random_range(0..4u8) {
                    0 => Vector::new((x[0] + s * (x[1] - x[0])) as f32, y[0] as f32),
                    1 => Vector::new((x[0] + s * (x[1] - x[0])) as f32, y[1] as f32),
                    2 => Vector::new(x[0] as f32, (y[0] + s * (y[1] - y[0])) as f32),
                    _ => Vector::new(x[1] as f32, (y[0] + s * (y[1] - y[0])) as f32),
                }
            }
        };
        if exp
            .intruders
            .iter()
            .all(|spec| origin(&mut rng, spec, start, goal, min_d, 2_000).is_some())
        {
            return Ok(());
        }
    }
    Err(format!(
        "no start of {starts} drawn admits an origin ≥ {min_d} m from the start and the goal for every intruder: the rule cannot be met"
    ))
}

/// [`check`] for a multi-agent scenario: the origins must keep clear of every aircraft's
/// start (drawn from its box, jitter ignored) and goal centre.
fn check_multi(exp: &Scenario, rng: &mut Pcg64Mcg, min_d: f32, draws: usize) -> Result<(), String> {
    for _ in 0..draws {
        let mut avoid = Vec::with_capacity(2 * exp.aircraft.len());
        for k in 0..exp.aircraft.len() {
            let b = exp.aircraft_start(k);
            avoid.push(Vector::new(
                uniform(rng, b.x_m) as f32,
                uniform(rng, b.y_m) as f32,
            ));
            let g = exp.aircraft_goal(k);
            avoid.push(Vector::new(g[0] as f32, g[1] as f32));
        }
        if exp
            .intruders
            .iter()
            .all(|spec| origin_clear_of(rng, spec, &avoid, min_d, 2_000).is_some())
        {
            return Ok(());
        }
    }
    Err(format!(
        "no set of {draws} aircraft starts drawn admits an origin ≥ {min_d} m from every start and goal for every intruder: the rule cannot be met"
    ))
}
