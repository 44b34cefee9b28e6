//! The `orca` baseline: optimal reciprocal collision avoidance (van den Berg, Guy, Lin &
//! Manocha, "Reciprocal n-body collision avoidance", ISRR 2009 / STAR 70, 2011).
//!
//! Every step each hazard gives a half-plane of velocities that keep the ownship clear of
//! it for `time_horizon_s` (its ORCA line, §4 of the paper); the velocity nearest the
//! preferred one (at the goal, at cruise speed) inside every half-plane and the speed disc
//! is the solution of a two-dimensional linear program, solved incrementally (§5.2, the
//! randomised algorithm of de Berg et al. without the shuffle; RVO2's `linearProgram2`), and
//! when the half-planes leave nothing, the velocity that violates them least (§5.3, RVO2's
//! `linearProgram3`). ORCA assumes a holonomic agent that takes any velocity at once; this
//! aircraft turns at most `max_turn_deg` a step and flies a fixed speed (or one in its speed
//! range), so the chosen velocity is **projected onto what one step can reach** — the
//! nearest heading within the turn limit, the nearest speed — and ORCA's guarantee of
//! collision-free motion no longer holds (docs/src/design/modelling.md).
//!
//! Hazards: an intruder is a disc of radius separation + buffer moving with its velocity;
//! intruders never react, so the ownship takes `intruder_responsibility` (1: all) of the
//! avoidance, not ORCA's reciprocal half. A circular obstacle is a static disc of its radius
//! plus the margin; a rectangle a static disc of the margin at its point nearest the ownship
//! (RVO2's polygon-obstacle lines are not reproduced).
//!
//! Why not a crate: `dodgy_2d` (a port of RVO2) draws a direction from the thread's global
//! generator (`rand::random`) when a relative velocity sits exactly on a cut-off centre,
//! which would make an evaluation irreproducible, and hides the half-planes this module's
//! tests check against hand-solved programs.

use rapier2d::math::Vector;

use serde::{Deserialize, Serialize};

use crate::agents::Policy;
use crate::fields::{Field, Limit, Real};
use crate::sim::scenario::{Obstacle, Scenario};
use crate::sim::{UasEnv, wrap_angle};

/// Tuning of ORCA: the experiment file's `[baselines.orca]` table (absent fields take the
/// defaults below), echoed into every evaluation summary of the baseline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OrcaConfig {
    /// Time horizon τ (s) of an intruder's half-plane: velocities clear of it for τ.
    pub time_horizon_s: f32,
    /// Time horizon (s) of a static obstacle's half-plane.
    pub obstacle_time_horizon_s: f32,
    /// Clearance (m) kept beyond the separation standard (and beyond the position-noise
    /// radius for obstacles, when the experiment has one).
    pub buffer_m: f32,
    /// Share of the avoidance the ownship takes for an intruder (ORCA's reciprocal 0.5
    /// assumes the other side takes the rest; scripted intruders never do).
    pub intruder_responsibility: f32,
}

impl Default for OrcaConfig {
    /// τ = 30 s for intruders (two aircraft closing at 40 m/s see each other 1.2 km out),
    /// 10 s for obstacles (the ownship covers 200 m: it turns away in time at 30° a step), a
    /// 40 m buffer (the velocity-obstacle planner's), and all of the avoidance for intruders.
    fn default() -> Self {
        OrcaConfig {
            time_horizon_s: 30.0,
            obstacle_time_horizon_s: 10.0,
            buffer_m: 40.0,
            intruder_responsibility: 1.0,
        }
    }
}

/// `[baselines.orca]`'s fields.
pub const FIELDS: &[Field] = &[
    Field::new(
        "time_horizon_s",
        "s",
        Limit::Real(Real::Positive),
        "time horizon of an intruder's half-plane: velocities clear of it for this long",
    ),
    Field::new(
        "obstacle_time_horizon_s",
        "s",
        Limit::Real(Real::Positive),
        "time horizon of a static obstacle's half-plane",
    ),
    Field::new(
        "buffer_m",
        "m",
        Limit::Real(Real::AtLeast(0.0, 1.0e7)),
        "clearance kept beyond the separation standard (and the position-noise radius)",
    ),
    Field::new(
        "intruder_responsibility",
        "-",
        Limit::Real(Real::Within(0.0, 1.0)),
        "share of the avoidance taken for an intruder (0.5: ORCA's reciprocal split)",
    ),
];

/// Below this a determinant or a length counts as zero (RVO2's `RVO_EPSILON`).
const EPS: f32 = 1e-5;

/// A directed line: the permitted half-plane lies to its left (RVO2's `Line`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Line {
    /// A point on the line.
    pub(crate) point: Vector,
    /// Its unit direction.
    pub(crate) direction: Vector,
}

/// The 2-D cross product a × b.
fn det(a: Vector, b: Vector) -> f32 {
    a.x * b.y - a.y * b.x
}

/// ORCA's half-plane for one hazard (paper §4, eq. 5; RVO2 `computeNewVelocity`): `rel_pos`
/// the hazard's position minus the ownship's, `rel_vel` the ownship's velocity minus the
/// hazard's, `radius` the combined radius, `tau` the time horizon, `dt` the step (used when
/// already inside the disc), `share` of the avoidance taken (0.5 reciprocal, 1 alone).
pub(crate) fn orca_line(
    own_vel: Vector,
    rel_pos: Vector,
    rel_vel: Vector,
    radius: f32,
    tau: f32,
    dt: f32,
    share: f32,
) -> Line {
    let dist_sq = rel_pos.length_squared();
    let r_sq = radius * radius;
    let (direction, u) = if dist_sq > r_sq {
        // Outside: the velocity obstacle is the cone to the disc, cut off by the disc of
        // radius r/τ around rel_pos/τ. w runs from the cut-off centre to rel_vel.
        let w = rel_vel - rel_pos / tau;
        let w_len_sq = w.length_squared();
        let dot1 = w.dot(rel_pos);
        if dot1 < 0.0 && dot1 * dot1 > r_sq * w_len_sq {
            // Nearest boundary point on the cut-off circle.
            let w_len = w_len_sq.sqrt();
            let unit_w = w / w_len;
            (
                Vector::new(unit_w.y, -unit_w.x),
                (radius / tau - w_len) * unit_w,
            )
        } else {
            // Nearest boundary point on a leg of the cone.
            let leg = (dist_sq - r_sq).sqrt();
            let direction = if det(rel_pos, w) > 0.0 {
                Vector::new(
                    rel_pos.x * leg - rel_pos.y * radius,
                    rel_pos.x * radius + rel_pos.y * leg,
                ) / dist_sq
            } else {
                -Vector::new(
                    rel_pos.x * leg + rel_pos.y * radius,
                    -rel_pos.x * radius + rel_pos.y * leg,
                ) / dist_sq
            };
            (direction, rel_vel.dot(direction) * direction - rel_vel)
        }
    } else {
        // Inside already: leave within one step (the cut-off circle of time dt).
        let w = rel_vel - rel_pos / dt;
        let w_len = w.length().max(EPS);
        let unit_w = w / w_len;
        (
            Vector::new(unit_w.y, -unit_w.x),
            (radius / dt - w_len) * unit_w,
        )
    };
    Line {
        point: own_vel + share * u,
        direction,
    }
}

/// The optimum on line `k` subject to lines `0..k` and |v| ≤ `radius` (RVO2
/// `linearProgram1`); `None` when that part of the line is empty.
fn on_line(
    lines: &[Line],
    k: usize,
    radius: f32,
    opt: Vector,
    direction_opt: bool,
) -> Option<Vector> {
    let line = lines[k];
    let dot = line.point.dot(line.direction);
    let discriminant = dot * dot + radius * radius - line.point.length_squared();
    if discriminant < 0.0 {
        return None; // the speed disc misses the line
    }
    let sqrt_d = discriminant.sqrt();
    let (mut t_left, mut t_right) = (-dot - sqrt_d, -dot + sqrt_d);
    for other in &lines[..k] {
        let denominator = det(line.direction, other.direction);
        let numerator = det(other.direction, line.point - other.point);
        if denominator.abs() <= EPS {
            // Parallel: either all of line k is on the permitted side of `other` or none.
            if numerator < 0.0 {
                return None;
            }
            continue;
        }
        let t = numerator / denominator;
        if denominator >= 0.0 {
            t_right = t_right.min(t);
        } else {
            t_left = t_left.max(t);
        }
        if t_left > t_right {
            return None;
        }
    }
    let t = if direction_opt {
        if opt.dot(line.direction) > 0.0 {
            t_right
        } else {
            t_left
        }
    } else {
        line.direction.dot(opt - line.point).clamp(t_left, t_right)
    };
    Some(line.point + t * line.direction)
}

/// The velocity nearest `opt` (or, with `direction_opt`, furthest along the unit `opt`)
/// inside every half-plane and |v| ≤ `radius` (RVO2 `linearProgram2`): `Ok(v)`, or
/// `Err((k, v))` when line `k` leaves nothing, with `v` the optimum of lines `0..k`.
fn solve_within(
    lines: &[Line],
    radius: f32,
    opt: Vector,
    direction_opt: bool,
) -> Result<Vector, (usize, Vector)> {
    let mut result = if direction_opt {
        opt * radius
    } else if opt.length_squared() > radius * radius {
        opt.normalize_or_zero() * radius
    } else {
        opt
    };
    for (k, line) in lines.iter().enumerate() {
        if det(line.direction, line.point - result) > 0.0 {
            // The current optimum violates line k: the new one lies on it.
            match on_line(lines, k, radius, opt, direction_opt) {
                Some(v) => result = v,
                None => return Err((k, result)),
            }
        }
    }
    Ok(result)
}

/// When the half-planes from line `first` on leave nothing inside the disc: the velocity
/// that minimises the largest violation (paper §5.3; RVO2 `linearProgram3`, without
/// obstacle lines held hard), starting from `result`, the optimum of the lines before.
fn least_violating(lines: &[Line], first: usize, radius: f32, mut result: Vector) -> Vector {
    let mut distance = 0.0f32;
    for i in first..lines.len() {
        let li = lines[i];
        if det(li.direction, li.point - result) <= distance {
            continue; // violated no more than the current worst
        }
        // The lines bisecting li and each earlier line: on their left, line j is violated
        // no more than li.
        let mut projected = Vec::with_capacity(i);
        for lj in &lines[..i] {
            let determinant = det(li.direction, lj.direction);
            let point = if determinant.abs() <= EPS {
                if li.direction.dot(lj.direction) > 0.0 {
                    continue; // same direction
                }
                0.5 * (li.point + lj.point)
            } else {
                li.point + (det(lj.direction, li.point - lj.point) / determinant) * li.direction
            };
            projected.push(Line {
                point,
                direction: (lj.direction - li.direction).normalize_or_zero(),
            });
        }
        let inward = Vector::new(-li.direction.y, li.direction.x);
        if let Ok(v) = solve_within(&projected, radius, inward, true) {
            result = v;
        }
        distance = det(li.direction, li.point - result);
    }
    result
}

/// ORCA's new velocity: nearest `preferred` inside every half-plane and |v| ≤ `max_speed`,
/// or the least violating one when they leave nothing.
pub(crate) fn solve(lines: &[Line], max_speed: f32, preferred: Vector) -> Vector {
    match solve_within(lines, max_speed, preferred, false) {
        Ok(v) => v,
        Err((k, v)) => least_violating(lines, k, max_speed, v),
    }
}

/// The velocity one step can reach nearest `v`: a heading within `max_turn` (rad) of
/// `heading`, and a speed in `[lo, hi]` (lo = hi at fixed speed). Returns (heading change,
/// speed). A wanted velocity of (almost) zero keeps the heading.
pub(crate) fn reachable(v: Vector, heading: f32, max_turn: f32, lo: f32, hi: f32) -> (f32, f32) {
    let len = v.length();
    if len <= EPS {
        return (0.0, lo);
    }
    let off = wrap_angle(v.y.atan2(v.x) - heading);
    let delta = off.clamp(-max_turn, max_turn);
    // Inside the heading window the nearest point keeps v's direction; outside it lies on
    // the window's edge ray, at v's projection onto it.
    let along = if delta == off {
        len
    } else {
        len * (off - delta).cos()
    };
    (delta, along.clamp(lo, hi))
}

/// ORCA controller for one ownship among non-reacting intruders and static obstacles.
#[derive(Debug, Clone)]
pub struct Orca {
    config: OrcaConfig,
    /// Preferred speed (the experiment's initial speed).
    cruise_mps: f32,
    /// Reachable speeds [lo, hi]: the speed range under speed control, else the cruise.
    speeds: [f32; 2],
}

impl Orca {
    /// The controller for `exp` with `config`.
    pub fn new(config: OrcaConfig, exp: &Scenario) -> Self {
        let cruise_mps = exp.dynamics.initial_speed_mps as f32;
        let speeds = if exp.dynamics.speed_control {
            let [lo, hi] = exp.dynamics.speed_range_mps;
            [lo as f32, hi as f32]
        } else {
            [cruise_mps, cruise_mps]
        };
        Orca {
            config,
            cruise_mps,
            speeds,
        }
    }

    /// Every hazard's half-plane for the ownship of `env`, flying `own_vel`, from the
    /// episode's scenario (a randomised one may have drawn its radii and noise).
    fn lines(&self, env: &UasEnv, own_vel: Vector) -> Vec<Line> {
        let c = &self.config;
        let exp = env.scenario();
        let p = env.position();
        let dt = exp.dynamics.dt_s as f32;
        let air = env.airspace();
        let separation = exp.safety.separation_m as f32;
        // Clearance from obstacles: separation + the largest position error + buffer.
        let margin = separation + exp.uncertainty.max_error_m() as f32 + c.buffer_m;
        let mut lines = Vec::with_capacity(air.obstacle_count() + env.intruders().len());
        for i in 0..air.obstacle_count() {
            let (at, radius) = match exp.obstacles.get(i) {
                Some(Obstacle::Circle { radius_m, .. }) => {
                    (air.obstacle_center(i), *radius_m as f32 + margin)
                }
                _ => (air.obstacle_closest_point(i, p), margin),
            };
            lines.push(orca_line(
                own_vel,
                at - p,
                own_vel,
                radius,
                c.obstacle_time_horizon_s,
                dt,
                1.0,
            ));
        }
        for (j, intruder) in env.intruders().iter().enumerate() {
            // Another ORCA aircraft takes half of the avoidance (van den Berg et al. 2011,
            // §5: reciprocity); anything else, `intruder_responsibility` of it.
            let share = if env.reciprocates(j) {
                0.5
            } else {
                c.intruder_responsibility
            };
            lines.push(orca_line(
                own_vel,
                intruder.position - p,
                own_vel - intruder.velocity,
                separation + c.buffer_m,
                c.time_horizon_s,
                dt,
                share,
            ));
        }
        lines
    }
}

impl Policy for Orca {
    fn name(&self) -> String {
        "orca".into()
    }

    fn fork(&self) -> Option<Box<dyn Policy + Send>> {
        Some(Box::new(self.clone()))
    }

    fn settings(&self) -> Option<serde_json::Value> {
        serde_json::to_value(&self.config).ok()
    }

    fn act(&mut self, env: &UasEnv, _obs: &[f32], action: &mut [f32]) {
        let heading = env.heading();
        let own_vel = env.speed() * Vector::new(heading.cos(), heading.sin());
        let preferred = (env.goal() - env.position()).normalize_or_zero() * self.cruise_mps;
        let lines = self.lines(env, own_vel);
        let wanted = solve(&lines, self.speeds[1], preferred);
        let (delta, speed) = reachable(
            wanted,
            heading,
            env.max_turn_rad(),
            self.speeds[0],
            self.speeds[1],
        );
        action[0] = env.heading_action(delta);
        if action.len() > 1 {
            action[1] = env.speed_action(speed);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vector, b: Vector, tol: f32) -> bool {
        (a - b).length() <= tol
    }

    fn line(point: [f32; 2], direction: [f32; 2]) -> Line {
        Line {
            point: Vector::new(point[0], point[1]),
            direction: Vector::new(direction[0], direction[1]).normalize(),
        }
    }

    #[test]
    fn the_program_meets_hand_solved_optima() {
        let pref = Vector::new(20.0, 0.0);
        // No constraint: the preferred velocity itself.
        assert_eq!(solve(&[], 20.0, pref), pref);
        // vy ≥ 5 (the left of a line pointing +x through (0, 5)) in the 20 m/s disc: the
        // disc's edge at vy = 5, vx = √(400 − 25).
        let up = line([0.0, 5.0], [1.0, 0.0]);
        assert!(close(
            solve(&[up], 20.0, pref),
            Vector::new(375f32.sqrt(), 5.0),
            1e-4
        ));
        // And vx ≤ 10 (left of a line pointing +y through (10, 0)): the corner (10, 5).
        let left = line([10.0, 0.0], [0.0, 1.0]);
        assert!(close(
            solve(&[up, left], 20.0, pref),
            Vector::new(10.0, 5.0),
            1e-4
        ));
        assert!(close(
            solve(&[left, up], 20.0, pref),
            Vector::new(10.0, 5.0),
            1e-4
        ));
        // A preferred velocity already permitted stays.
        let slow = Vector::new(5.0, 8.0);
        assert_eq!(solve(&[up, left], 20.0, slow), slow);
        // Infeasible: vy ≥ 5 and vy ≤ −5 — the least violating velocity is on vy = 0
        // (violating both by 5), inside the disc.
        let down = line([0.0, -5.0], [-1.0, 0.0]);
        let v = solve(&[up, down], 20.0, pref);
        assert!(v.y.abs() < 1e-3 && v.length() <= 20.0 + 1e-3, "{v:?}");
    }

    #[test]
    fn a_head_on_intruder_gives_the_leg_of_its_cone() {
        // Ownship at the origin flying +x at 20 m/s, intruder 1 km ahead flying −x at 20 m/s:
        // relative position (1000, 0), relative velocity (40, 0), combined radius 150 m,
        // τ = 60 s. w = (40 − 1000/60, 0) points away from the cut-off centre along the
        // axis, so the nearest boundary is the right leg: direction −(p·leg, −p·r)/|p|² with
        // leg = √(1000² − 150²).
        let own = Vector::new(20.0, 0.0);
        let l = orca_line(
            own,
            Vector::new(1000.0, 0.0),
            Vector::new(40.0, 0.0),
            150.0,
            60.0,
            1.0,
            0.5,
        );
        let leg = (1.0e6f32 - 22_500.0).sqrt();
        let d = -Vector::new(1000.0 * leg, -1000.0 * 150.0) / 1.0e6;
        assert!(close(l.direction, d, 1e-5), "{:?}", l.direction);
        // u = (v·d)d − v; the line passes through own + u/2.
        let rel = Vector::new(40.0, 0.0);
        let u = rel.dot(d) * d - rel;
        assert!(close(l.point, own + 0.5 * u, 1e-4), "{:?}", l.point);
        // The ownship's current velocity is forbidden, the solution turns it off the axis
        // (to its right, the line's side) and keeps it clear.
        assert!(det(l.direction, l.point - own) > 0.0);
        let v = solve(&[l], 20.0, own);
        assert!(det(l.direction, l.point - v) <= 1e-4 && v.y < 0.0, "{v:?}");
        // Alone (share 1) it moves twice as far.
        let alone = orca_line(own, Vector::new(1000.0, 0.0), rel, 150.0, 60.0, 1.0, 1.0);
        assert!(close(alone.point, own + u, 1e-4));
    }

    #[test]
    fn a_far_intruder_behind_the_cut_off_gives_the_circle() {
        // An intruder 1 km ahead closing at 1 m/s with τ = 10 s: w = (1 − 100, 0) points
        // back towards the ownship past the cut-off disc (radius 15 around (100, 0)): the
        // nearest boundary is the cut-off circle, the line perpendicular to w at distance
        // r/τ − |w| = 15 − 99 from the relative velocity (negative: already permitted).
        let own = Vector::new(20.0, 0.0);
        let rel = Vector::new(1.0, 0.0);
        let l = orca_line(own, Vector::new(1000.0, 0.0), rel, 150.0, 10.0, 1.0, 1.0);
        assert!(
            close(l.direction, Vector::new(0.0, 1.0), 1e-6),
            "{:?}",
            l.direction
        );
        assert!(
            close(l.point, own + Vector::new(84.0, 0.0), 1e-3),
            "{:?}",
            l.point
        );
        assert!(
            det(l.direction, l.point - own) <= 0.0,
            "the current velocity is permitted"
        );
    }

    #[test]
    fn the_wanted_velocity_is_projected_onto_the_turn_limit() {
        let turn = 30f32.to_radians();
        // Within the window at fixed speed: its heading, the cruise speed.
        let v = 20.0 * Vector::new(10f32.to_radians().cos(), 10f32.to_radians().sin());
        let (d, s) = reachable(v, 0.0, turn, 20.0, 20.0);
        assert!((d - 10f32.to_radians()).abs() < 1e-5 && s == 20.0);
        // 50° off to the left: the limit, +30°.
        let v = 20.0 * Vector::new(50f32.to_radians().cos(), 50f32.to_radians().sin());
        let (d, _) = reachable(v, 0.0, turn, 20.0, 20.0);
        assert!((d - turn).abs() < 1e-6);
        // Behind and to the right across the ±π seam, from a heading of 170°: −170° is 20°
        // to the left.
        let h = 170f32.to_radians();
        let v = Vector::new((-170f32).to_radians().cos(), (-170f32).to_radians().sin());
        let (d, _) = reachable(v, h, turn, 20.0, 20.0);
        assert!((d - 20f32.to_radians()).abs() < 1e-4, "{d}");
        // With a speed range: 50° off at 30 m/s lands on the +30° edge at 30·cos 20°.
        let v = 30.0 * Vector::new(50f32.to_radians().cos(), 50f32.to_radians().sin());
        let (d, s) = reachable(v, 0.0, turn, 0.0, 40.0);
        assert!((d - turn).abs() < 1e-6 && (s - 30.0 * 20f32.to_radians().cos()).abs() < 1e-3);
        // Straight back: the edge ray's projection is negative, so the slowest speed.
        let (_, s) = reachable(Vector::new(-10.0, 0.0), 0.0, turn, 5.0, 40.0);
        assert_eq!(s, 5.0);
        // Nothing wanted: keep the heading.
        assert_eq!(reachable(Vector::ZERO, 1.0, turn, 20.0, 20.0), (0.0, 20.0));
    }
}
