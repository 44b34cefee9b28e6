//! Validation of a scenario: the limits of the field table (`fields.rs`) and the
//! consistency between fields, reported against the dotted field.

use crate::fields::Violation;
use crate::sim::scenario::{FIELDS, Obstacle, Protocol, Scenario, Start};

/// The bounds every scenario is checked against. They keep every quantity and every
/// product of the f32 simulation finite and non-zero where it divides, and a run inside a
/// laptop's memory (docs/src/guide/experiments.md, "Limits").
pub mod limits {
    /// Largest coordinate, extent, radius or scale (m): 10,000 km.
    pub const MAX_LENGTH_M: f64 = 1.0e7;
    /// Smallest positive radius, scale, spacing or grid (m).
    pub const MIN_LENGTH_M: f64 = 1.0e-3;
    /// Integration step range (s).
    pub const DT_S: [f64; 2] = [1.0e-3, 3600.0];
    /// Largest speed (m/s).
    pub const MAX_SPEED_MPS: f64 = 1.0e4;
    /// Largest magnitude of a reward coefficient.
    pub const MAX_COEFFICIENT: f64 = 1.0e6;
    /// Range of `reward.scale` and `reward.length_unit_m`.
    pub const SCALE: [f64; 2] = [1.0e-6, 1.0e6];
    /// Most obstacles and most intruders.
    pub const MAX_HAZARDS: usize = 256;
    /// Most aircraft of a multi-agent scenario.
    pub const MAX_AIRCRAFT: usize = 64;
    /// Most steps of an episode.
    pub const MAX_EPISODE_STEPS: u32 = 100_000;
    /// Most episodes of a test protocol (boundary starts or seeded episodes).
    pub const MAX_PROTOCOL_EPISODES: usize = 100_000;
    /// Most recorded trajectory points of a protocol (episodes × steps): every episode's
    /// path is kept for the summary's recording, about 50 bytes a point.
    pub const MAX_PROTOCOL_POINTS: u64 = 20_000_000;
}

type Checked = std::result::Result<(), Violation>;

fn fail(field: impl Into<String>, message: impl Into<String>) -> Violation {
    Violation {
        field: field.into(),
        message: message.into(),
    }
}

impl Scenario {
    /// The consistency between fields, once every field is within its limit
    /// ([`crate::sim::scenario::FIELDS`]): the goal, the start box and every obstacle inside
    /// the map, regions that an episode can leave without a conflict, a spawn rule that can
    /// be met, a test protocol that fits in memory.
    pub fn check_consistency(&self) -> Checked {
        let inside = |p: [f64; 2]| {
            p[0] >= self.map.x_m[0]
                && p[0] <= self.map.x_m[1]
                && p[1] >= self.map.y_m[0]
                && p[1] <= self.map.y_m[1]
        };
        if !inside(self.goal.position_m) {
            return Err(fail("goal.position_m", "goal lies outside the map"));
        }
        if self.safety.well_clear_m() < self.safety.nmac_m() {
            return Err(fail(
                "safety.well_clear_m",
                format!(
                    "{} m is inside the near-collision radius safety.nmac_m = {} m",
                    self.safety.well_clear_m(),
                    self.safety.nmac_m()
                ),
            ));
        }
        if let Some(r) = self.reward.conflict_radius_m
            && r < self.safety.separation_m
        {
            return Err(fail(
                "reward.conflict_radius_m",
                format!(
                    "{r} m is inside the separation standard safety.separation_m = {} m: \
                     a conflict the protocols count would go unpaid",
                    self.safety.separation_m
                ),
            ));
        }
        if let Start::Box { x_m, y_m } = &self.start
            && (!inside([x_m[0], y_m[0]]) || !inside([x_m[1], y_m[1]]))
        {
            return Err(fail("start", "start box lies (partly) outside the map"));
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            let (lo, hi) = match o {
                Obstacle::Circle { center_m, radius_m } => (
                    [center_m[0] - radius_m, center_m[1] - radius_m],
                    [center_m[0] + radius_m, center_m[1] + radius_m],
                ),
                Obstacle::Rectangle { x_m, y_m } => ([x_m[0], y_m[0]], [x_m[1], y_m[1]]),
            };
            if !inside(lo) || !inside(hi) {
                return Err(fail(
                    format!("obstacles[{i}]"),
                    "obstacle lies (partly) outside the map",
                ));
            }
        }
        self.check_reachable()?;
        crate::sim::spawn::check(self).map_err(|m| fail("spawn.min_intruder_distance_m", m))?;
        if self.reward.c_1 != 0.0 && self.intruders.is_empty() && self.aircraft.len() < 2 {
            return Err(fail(
                "reward.c_1",
                "the arctan term sums over intruders, and this experiment has none",
            ));
        }
        if let Protocol::BoundaryStarts { spacing_m } = self.evaluation.protocol {
            let perimeter = self.map.perimeter_m();
            if spacing_m > perimeter / 2.0 {
                return Err(fail(
                    "evaluation.protocol.spacing_m",
                    format!(
                        "{spacing_m} m leaves fewer than 2 starts on the {perimeter} m boundary"
                    ),
                ));
            }
        }
        let n = self.protocol_episodes();
        if n > limits::MAX_PROTOCOL_EPISODES {
            return Err(fail(
                "evaluation.protocol",
                format!(
                    "{n} test episodes; at most {}",
                    limits::MAX_PROTOCOL_EPISODES
                ),
            ));
        }
        self.check_randomized()?;
        self.check_multi()?;
        let points = n as u64 * u64::from(self.episode.max_steps);
        if points > limits::MAX_PROTOCOL_POINTS {
            return Err(fail(
                "episode.max_steps",
                format!(
                    "{n} test episodes × {} steps = {points} recorded positions; at most {} \
                     (lower episode.max_steps or the protocol's size)",
                    self.episode.max_steps,
                    limits::MAX_PROTOCOL_POINTS
                ),
            ));
        }
        Ok(())
    }

    /// Every field within its limit, then [`Scenario::check_consistency`] (the scenario on
    /// its own, as the Python binding and tests build it).
    pub fn validate(&self) -> Checked {
        let root = toml::Value::try_from(self).map_err(|e| fail("", e.to_string()))?;
        let sections = [crate::fields::Section {
            prefix: "",
            about: "",
            fields: FIELDS,
            defaults: None,
        }];
        crate::fields::check(&root, &sections)?;
        self.check_consistency()
    }
}

impl Scenario {
    /// Counts the lists can meet, an observation of fixed width where a count varies, a
    /// curriculum with something to widen, and every distribution's support valid: each
    /// extreme value on its own (the others nominal) is checked as the field's value,
    /// limits and consistency both.
    fn check_randomized(&self) -> Checked {
        if let Some(n) = self.spawn.obstacle_count
            && n as usize > self.obstacles.len()
        {
            return Err(fail(
                "spawn.obstacle_count",
                format!("{n} obstacles, but {} are listed", self.obstacles.len()),
            ));
        }
        if self.spawn.intruder_count.is_some_and(|n| n > 0) && self.intruders.is_empty() {
            return Err(fail(
                "spawn.intruder_count",
                "no [[intruders]] entry to fly",
            ));
        }
        if self.observation.intruder_order == super::IntruderOrder::Shuffled && self.is_multi() {
            return Err(fail(
                "observation.intruder_order",
                "`shuffled` is for a single ownship's intruders, not a multi-agent scenario's traffic",
            ));
        }
        if let Some(c) = &self.curriculum {
            c.check()?;
            if self.randomize.is_empty() {
                return Err(fail(
                    "curriculum",
                    "nothing in this scenario takes a distribution to widen",
                ));
            }
        }
        for r in &self.randomize {
            for x in r.dist.extremes() {
                let mut s = self.clone();
                s.randomize.clear();
                s.curriculum = None;
                super::random::apply(&mut s, &r.field, x).map_err(|m| fail(&r.field, m))?;
                s.validate().map_err(|v| {
                    let at = match x {
                        super::random::Drawn::Value(v) => format!("{v}"),
                        super::random::Drawn::Range(r) => format!("[{}, {}]", r[0], r[1]),
                    };
                    fail(
                        &r.field,
                        format!("its distribution reaches {at}, where {v}"),
                    )
                })?;
            }
        }
        Ok(())
    }

    /// The goal region and the start region must not lie wholly inside one obstacle's
    /// separation zone (obstacle grown by `safety.separation_m`): every episode would be a
    /// conflict. Both shapes are convex, so a region is inside when its extreme points are.
    fn check_reachable(&self) -> Checked {
        let sep = self.safety.separation_m;
        // Signed distance from `p` to the boundary of an obstacle's separation zone (the
        // obstacle grown by `sep`), negative inside; exact for the circle and for the
        // rectangle's rounded grown shape.
        let grown_distance = |o: &Obstacle, p: [f64; 2], grow: f64| -> f64 {
            match o {
                Obstacle::Circle { center_m, radius_m } => {
                    (p[0] - center_m[0]).hypot(p[1] - center_m[1]) - radius_m - grow
                }
                Obstacle::Rectangle { x_m, y_m } => {
                    let dx = (x_m[0] - p[0]).max(p[0] - x_m[1]);
                    let dy = (y_m[0] - p[1]).max(p[1] - y_m[1]);
                    let outside = dx.max(0.0).hypot(dy.max(0.0));
                    outside + dx.max(dy).min(0.0) - grow
                }
            }
        };
        let zone_distance = |o: &Obstacle, p: [f64; 2]| grown_distance(o, p, sep);
        let paid = self.reward.paid_radius_m(sep);
        for (i, o) in self.obstacles.iter().enumerate() {
            // A disk lies inside a convex zone when its centre is at least its radius deep.
            let depth = -zone_distance(o, self.goal.position_m);
            let r = self.goal.radius_m;
            if depth >= r {
                return Err(fail(
                    "goal",
                    format!(
                        "the goal region lies inside obstacles[{i}]'s separation zone: no \
                         episode can reach it without a conflict"
                    ),
                ));
            }
            // A goal step inside the paid radius is paid as a conflict (eq. 14's rule).
            if -grown_distance(o, self.goal.position_m, paid) >= r {
                return Err(fail(
                    "reward.conflict_radius_m",
                    format!(
                        "the goal region lies within {paid} m of obstacles[{i}]: no arrival \
                         would be paid as one"
                    ),
                ));
            }
            if let Start::Box { x_m, y_m } = &self.start {
                let corners = [
                    [x_m[0], y_m[0]],
                    [x_m[0], y_m[1]],
                    [x_m[1], y_m[0]],
                    [x_m[1], y_m[1]],
                ];
                if corners.iter().all(|&p| zone_distance(o, p) < 0.0) {
                    return Err(fail(
                        "start",
                        format!(
                            "every start lies inside obstacles[{i}]'s separation zone: each \
                             episode would begin in conflict"
                        ),
                    ));
                }
            }
        }
        if let Start::Box { x_m, y_m } = &self.start {
            for (i, t) in self.intruders.iter().enumerate() {
                // The farthest a start and this intruder's origin can be apart.
                let dx = (x_m[1] - t.x_m[0]).abs().max((t.x_m[1] - x_m[0]).abs());
                let dy = (y_m[1] - t.y_m[0]).abs().max((t.y_m[1] - y_m[0]).abs());
                if dx.hypot(dy) < sep {
                    return Err(fail(
                        format!("intruders[{i}]"),
                        format!(
                            "every origin lies within {sep} m (safety.separation_m) of every \
                             start: each episode would begin in conflict"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}
