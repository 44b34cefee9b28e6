//! The `velocity_obstacle` baseline: a sampling velocity-obstacle avoider in the style of
//! RVO2's sampling planner (van den Berg et al.), for both static obstacles and intruders.
//!
//! Every step it scores a grid of reachable velocities — heading changes within the turn
//! limit, and speeds within the speed range when the experiment has speed control — by
//! `|v_pref − v| + ttc_weight / ttc(v)`, where `v_pref` flies at the goal at cruise speed and
//! `ttc(v)` is the time until the ownship, holding `v`, comes within the separation plus a
//! buffer of an obstacle or of an intruder holding its own velocity (rapier/parry shape casts
//! against the airspace's colliders). It picks the cheapest.
//!
//! Why not a crate: ORCA proper (e.g. `dodgy_2d`) solves for a holonomic velocity in a
//! half-plane intersection and assumes reciprocating agents; our ownship is turn-rate limited
//! (±30° per step, fixed speed in most cases) and the intruders never react, so the
//! reachable-velocity sampling form is the one that fits the action space.

use rapier2d::math::Vector;

use serde::{Deserialize, Serialize};

use crate::agents::Policy;
use crate::fields::{Field, Limit, Real};
use crate::sim::scenario::Scenario;
use crate::sim::{UasEnv, wrap_angle};

/// Tuning of the velocity-obstacle avoider: the experiment file's
/// `[baselines.velocity_obstacle]` table (absent fields take the defaults below), echoed
/// into every evaluation summary of the baseline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VelocityObstacleConfig {
    /// Heading changes sampled evenly over [-max turn, +max turn] (odd keeps "straight on").
    pub heading_samples: usize,
    /// Speeds sampled evenly over the speed range (speed-control experiments only).
    pub speed_samples: usize,
    /// How far ahead (s) a velocity obstacle counts.
    pub horizon_s: f32,
    /// Clearance (m) kept beyond the separation standard (and beyond the position-noise
    /// radius, when the experiment has one).
    pub buffer_m: f32,
    /// Weight (m) of the time-to-conflict penalty `ttc_weight / ttc`.
    pub ttc_weight: f32,
}

impl Default for VelocityObstacleConfig {
    /// 25 headings (2.5° apart for ±30°), 9 speeds (5 m/s apart over 0–40 m/s), a 60 s
    /// horizon, a 40 m buffer, and a penalty weight of 600 m (a conflict 10 s ahead costs as
    /// much as flying at 60 m/s in the wrong direction).
    fn default() -> Self {
        VelocityObstacleConfig {
            heading_samples: 25,
            speed_samples: 9,
            horizon_s: 60.0,
            buffer_m: 40.0,
            ttc_weight: 600.0,
        }
    }
}

/// Sampling velocity-obstacle controller.
#[derive(Debug, Clone)]
pub struct VelocityObstacle {
    config: VelocityObstacleConfig,
    /// Clearance kept from obstacles: separation + noise radius + buffer.
    obstacle_margin_m: f32,
    cruise_mps: f32,
    speeds: Vec<f32>,
}

/// `[baselines.velocity_obstacle]`'s fields.
pub const FIELDS: &[Field] = &[
    Field::new(
        "heading_samples",
        "-",
        Limit::Int(1, 10_000),
        "heading changes sampled evenly over [-max turn, +max turn] (odd keeps straight on)",
    ),
    Field::new(
        "speed_samples",
        "-",
        Limit::Int(2, 10_000),
        "speeds sampled evenly over the speed range (speed-control experiments only)",
    ),
    Field::new(
        "horizon_s",
        "s",
        Limit::Real(Real::Positive),
        "how far ahead a velocity obstacle counts",
    ),
    Field::new(
        "buffer_m",
        "m",
        Limit::Real(Real::AtLeast(0.0, 1.0e7)),
        "clearance kept beyond the separation standard (and the position-noise radius)",
    ),
    Field::new(
        "ttc_weight",
        "m",
        Limit::Real(Real::AtLeast(0.0, 1.0e7)),
        "weight of the time-to-conflict penalty ttc_weight / ttc",
    ),
];

impl VelocityObstacle {
    /// The controller for `exp` with `config`.
    pub fn new(config: VelocityObstacleConfig, exp: &Scenario) -> Self {
        let cruise_mps = exp.dynamics.initial_speed_mps as f32;
        let speeds = if exp.dynamics.speed_control {
            let [lo, hi] = exp.dynamics.speed_range_mps;
            let n = config.speed_samples.max(2);
            (0..n)
                .map(|k| (lo + (hi - lo) * k as f64 / (n - 1) as f64) as f32)
                .collect()
        } else {
            Vec::new()
        };
        let obstacle_margin_m =
            (exp.safety.separation_m + exp.uncertainty.max_error_m()) as f32 + config.buffer_m;
        VelocityObstacle {
            config,
            obstacle_margin_m,
            cruise_mps,
            speeds,
        }
    }

    /// Earliest time to conflict of velocity `v` from the current state (∞ if none within
    /// the horizon).
    fn time_to_conflict(&self, env: &UasEnv, v: Vector) -> f32 {
        let c = &self.config;
        let p = env.position();
        let air = env.airspace();
        let mut ttc = f32::INFINITY;
        for i in 0..air.obstacle_count() {
            if let Some(t) =
                air.obstacle_time_to_conflict(i, p, v, self.obstacle_margin_m, c.horizon_s)
            {
                ttc = ttc.min(t);
            }
        }
        for (j, intruder) in env.intruders().iter().enumerate() {
            if let Some(t) =
                air.intruder_time_to_conflict(j, p, v, intruder.velocity, c.buffer_m, c.horizon_s)
            {
                ttc = ttc.min(t);
            }
        }
        ttc
    }
}

impl Policy for VelocityObstacle {
    fn name(&self) -> String {
        "velocity_obstacle".into()
    }

    fn fork(&self) -> Option<Box<dyn Policy + Send>> {
        Some(Box::new(self.clone()))
    }

    fn settings(&self) -> Option<serde_json::Value> {
        serde_json::to_value(&self.config).ok()
    }

    fn act(&mut self, env: &UasEnv, _obs: &[f32], action: &mut [f32]) {
        let c = &self.config;
        let to_goal = env.goal() - env.position();
        let goal_dir = to_goal.normalize_or_zero();
        let v_pref = goal_dir * self.cruise_mps;
        let max_turn = env.max_turn_rad();
        let n = c.heading_samples.max(1);
        let current_speed = env.speed();
        let speeds: &[f32] = if self.speeds.is_empty() {
            std::slice::from_ref(&current_speed)
        } else {
            &self.speeds
        };
        let mut best = (f32::INFINITY, 0.0f32, current_speed);
        for k in 0..n {
            let delta = if n == 1 {
                0.0
            } else {
                -max_turn + 2.0 * max_turn * k as f32 / (n - 1) as f32
            };
            let heading = wrap_angle(env.heading() + delta);
            let dir = Vector::new(heading.cos(), heading.sin());
            for &speed in speeds {
                let v = dir * speed;
                let ttc = self.time_to_conflict(env, v).max(1e-3);
                let penalty = if ttc.is_finite() {
                    c.ttc_weight / ttc
                } else {
                    0.0
                };
                let cost = (v_pref - v).length() + penalty;
                if cost < best.0 {
                    best = (cost, delta, speed);
                }
            }
        }
        action[0] = env.heading_action(best.1);
        if action.len() > 1 {
            action[1] = env.speed_action(best.2);
        }
    }
}
