//! Validation of an experiment: every value's range and the consistency between sections,
//! reported against the file and the dotted field.

use crate::error::{Error, Result};
use crate::sim::experiment::{Experiment, Obstacle, Protocol, Start, Uncertainty};

/// The bounds every experiment is checked against. They keep every quantity and every
/// product of the f32 simulation finite and non-zero where it divides, and a run inside a
/// laptop's memory (README, "Limits").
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
    /// Most steps of an episode.
    pub const MAX_EPISODE_STEPS: u32 = 100_000;
    /// Most episodes of a test protocol (boundary starts or seeded episodes).
    pub const MAX_PROTOCOL_EPISODES: usize = 100_000;
    /// Most recorded trajectory points of a protocol (episodes × steps): every episode's
    /// path is kept for the summary's recording, about 50 bytes a point.
    pub const MAX_PROTOCOL_POINTS: u64 = 20_000_000;
    /// Most observation values in one PPO batch (`num_envs × num_steps × observation
    /// length`): 2²⁶ f32, 256 MiB per rollout buffer.
    pub const MAX_BATCH_FLOATS: u64 = 1 << 26;
}

struct Check<'a> {
    origin: &'a str,
}

impl Check<'_> {
    fn fail(&self, field: impl Into<String>, message: impl Into<String>) -> Error {
        Error::Invalid {
            origin: self.origin.to_string(),
            field: field.into(),
            message: message.into(),
        }
    }
    /// Finite, and the same number in the f32 the simulation computes in: not beyond
    /// f32's range, not so small that it becomes 0 or subnormal.
    fn finite(&self, field: &str, v: f64) -> Result<()> {
        if !v.is_finite() {
            return Err(self.fail(field, format!("{v} is not a finite number")));
        }
        let f = v as f32;
        if !f.is_finite() || (v != 0.0 && !f.is_normal()) {
            return Err(self.fail(
                field,
                format!(
                    "{v:e} cannot be represented in f32, the simulation's precision \
                     (magnitude 0 or within {:e}..{:e})",
                    f32::MIN_POSITIVE,
                    f32::MAX
                ),
            ));
        }
        Ok(())
    }
    /// Finite with magnitude at most `max`.
    fn bounded(&self, field: &str, v: f64, max: f64) -> Result<()> {
        self.finite(field, v)?;
        if v.abs() > max {
            return Err(self.fail(field, format!("|{v:e}| exceeds the limit {max:e}")));
        }
        Ok(())
    }
    /// A coordinate or signed length (m).
    fn length(&self, field: &str, v: f64) -> Result<()> {
        self.bounded(field, v, limits::MAX_LENGTH_M)
    }
    /// A radius, scale or spacing (m): within [MIN_LENGTH_M, MAX_LENGTH_M].
    fn positive_length(&self, field: &str, v: f64) -> Result<()> {
        self.length(field, v)?;
        if v < limits::MIN_LENGTH_M {
            return Err(self.fail(
                field,
                format!("must be >= {} m, got {v}", limits::MIN_LENGTH_M),
            ));
        }
        Ok(())
    }
    /// A length that may be 0 (m).
    fn non_negative_length(&self, field: &str, v: f64) -> Result<()> {
        self.length(field, v)?;
        if v < 0.0 {
            return Err(self.fail(field, format!("must be >= 0, got {v}")));
        }
        Ok(())
    }
    fn within(&self, field: &str, v: f64, [lo, hi]: [f64; 2]) -> Result<()> {
        self.finite(field, v)?;
        if !(lo..=hi).contains(&v) {
            return Err(self.fail(field, format!("must be within [{lo}, {hi}], got {v}")));
        }
        Ok(())
    }
    fn range(&self, field: &str, r: [f64; 2], strict: bool) -> Result<()> {
        self.length(field, r[0])?;
        self.length(field, r[1])?;
        let bad = if strict { r[0] >= r[1] } else { r[0] > r[1] };
        if bad {
            let op = if strict { "<" } else { "<=" };
            Err(self.fail(
                field,
                format!("empty range [{}, {}]: need lower {op} upper", r[0], r[1]),
            ))
        } else {
            Ok(())
        }
    }
}

impl Experiment {
    /// Checks every value's range and the consistency between sections.
    pub fn validate(&self, origin: &str) -> Result<()> {
        let c = Check { origin };
        if self.name.trim().is_empty() {
            return Err(c.fail("name", "must not be empty"));
        }
        let d = &self.dynamics;
        c.within("dynamics.dt_s", d.dt_s, limits::DT_S)?;
        c.within(
            "dynamics.initial_speed_mps",
            d.initial_speed_mps,
            [0.0, limits::MAX_SPEED_MPS],
        )?;
        c.within("dynamics.max_turn_deg", d.max_turn_deg, [1.0e-3, 180.0])?;
        c.range("dynamics.speed_range_mps", d.speed_range_mps, true)?;
        c.within(
            "dynamics.speed_range_mps",
            d.speed_range_mps[0],
            [0.0, limits::MAX_SPEED_MPS],
        )?;
        c.within(
            "dynamics.speed_range_mps",
            d.speed_range_mps[1],
            [0.0, limits::MAX_SPEED_MPS],
        )?;

        c.range("map.x_m", self.map.x_m, true)?;
        c.range("map.y_m", self.map.y_m, true)?;
        let inside = |p: [f64; 2]| {
            p[0] >= self.map.x_m[0]
                && p[0] <= self.map.x_m[1]
                && p[1] >= self.map.y_m[0]
                && p[1] <= self.map.y_m[1]
        };
        c.length("goal.position_m", self.goal.position_m[0])?;
        c.length("goal.position_m", self.goal.position_m[1])?;
        if !inside(self.goal.position_m) {
            return Err(c.fail("goal.position_m", "goal lies outside the map"));
        }
        c.positive_length("goal.radius_m", self.goal.radius_m)?;

        match &self.start {
            Start::Boundary { grid_m } => c.positive_length("start.grid_m", *grid_m)?,
            Start::Box { x_m, y_m } => {
                c.range("start.x_m", *x_m, false)?;
                c.range("start.y_m", *y_m, false)?;
                if !inside([x_m[0], y_m[0]]) || !inside([x_m[1], y_m[1]]) {
                    return Err(c.fail("start", "start box lies (partly) outside the map"));
                }
            }
        }

        for (field, n) in [
            ("obstacles", self.obstacles.len()),
            ("intruders", self.intruders.len()),
        ] {
            if n > limits::MAX_HAZARDS {
                return Err(c.fail(
                    field,
                    format!("{n} entries; at most {}", limits::MAX_HAZARDS),
                ));
            }
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            let f = format!("obstacles[{i}]");
            let (lo, hi) = match o {
                Obstacle::Circle { center_m, radius_m } => {
                    c.length(&format!("{f}.center_m"), center_m[0])?;
                    c.length(&format!("{f}.center_m"), center_m[1])?;
                    c.positive_length(&format!("{f}.radius_m"), *radius_m)?;
                    (
                        [center_m[0] - radius_m, center_m[1] - radius_m],
                        [center_m[0] + radius_m, center_m[1] + radius_m],
                    )
                }
                Obstacle::Rectangle { x_m, y_m } => {
                    c.range(&format!("{f}.x_m"), *x_m, true)?;
                    c.range(&format!("{f}.y_m"), *y_m, true)?;
                    ([x_m[0], y_m[0]], [x_m[1], y_m[1]])
                }
            };
            if !inside(lo) || !inside(hi) {
                return Err(c.fail(&f, "obstacle lies (partly) outside the map"));
            }
        }

        for (i, s) in self.intruders.iter().enumerate() {
            let f = format!("intruders[{i}]");
            c.range(&format!("{f}.x_m"), s.x_m, false)?;
            c.range(&format!("{f}.y_m"), s.y_m, false)?;
            c.range(&format!("{f}.heading_deg"), s.heading_deg, false)?;
            c.within(
                &format!("{f}.speed_mps"),
                s.speed_mps,
                [0.0, limits::MAX_SPEED_MPS],
            )?;
        }
        c.non_negative_length("safety.separation_m", self.safety.separation_m)?;
        self.check_reachable(&c)?;

        c.non_negative_length(
            "spawn.min_intruder_distance_m",
            self.spawn.min_intruder_distance_m,
        )?;
        crate::sim::spawn::check(self).map_err(|m| c.fail("spawn.min_intruder_distance_m", m))?;

        if let Uncertainty::PositionRing {
            probability,
            radius_m,
        } = self.uncertainty
        {
            c.finite("uncertainty.probability", probability)?;
            if !(0.0..=1.0).contains(&probability) {
                return Err(c.fail("uncertainty.probability", "must be within [0, 1]"));
            }
            c.non_negative_length("uncertainty.radius_m", radius_m)?;
        }

        let o = &self.observation;
        c.positive_length("observation.goal_distance_scale_m", o.goal_distance_scale_m)?;
        c.within(
            "observation.velocity_scale_mps",
            o.velocity_scale_mps,
            [limits::MIN_LENGTH_M, limits::MAX_SPEED_MPS],
        )?;
        c.positive_length(
            "observation.obstacle_position_scale_m",
            o.obstacle_position_scale_m,
        )?;
        c.positive_length(
            "observation.obstacle_distance_scale_m",
            o.obstacle_distance_scale_m,
        )?;
        c.positive_length(
            "observation.intruder_position_scale_m",
            o.intruder_position_scale_m,
        )?;
        c.positive_length(
            "observation.intruder_distance_scale_m",
            o.intruder_distance_scale_m,
        )?;

        let r = &self.reward;
        c.within("reward.length_unit_m", r.length_unit_m, limits::SCALE)?;
        c.within("reward.scale", r.scale, limits::SCALE)?;
        for (f, v) in [
            ("reward.goal", r.goal),
            ("reward.c_g", r.c_g),
            ("reward.c_0", r.c_0),
            ("reward.c_1", r.c_1),
            ("reward.c_3", r.c_3),
        ] {
            c.bounded(f, v, limits::MAX_COEFFICIENT)?;
        }
        c.within(
            "reward.conflict",
            r.conflict,
            [0.0, limits::MAX_COEFFICIENT],
        )?;
        c.within("reward.c_2", r.c_2, [0.0, limits::MAX_COEFFICIENT])?;
        if r.c_1 != 0.0 && self.intruders.is_empty() {
            return Err(c.fail(
                "reward.c_1",
                "the arctan term sums over intruders, and this experiment has none",
            ));
        }

        if let Err((field, message)) = self.ppo.validate() {
            return Err(c.fail(field, message));
        }
        if let Err((field, message)) = self.baselines.velocity_obstacle.validate() {
            return Err(c.fail(format!("baselines.velocity_obstacle.{field}"), message));
        }
        if !(1..=limits::MAX_EPISODE_STEPS).contains(&self.episode.max_steps) {
            return Err(c.fail(
                "episode.max_steps",
                format!("must be within 1..={}", limits::MAX_EPISODE_STEPS),
            ));
        }
        match self.evaluation.protocol {
            Protocol::BoundaryStarts { spacing_m } => {
                c.positive_length("evaluation.protocol.spacing_m", spacing_m)?;
                let perimeter = self.map.perimeter_m();
                if spacing_m > perimeter / 2.0 {
                    return Err(c.fail(
                        "evaluation.protocol.spacing_m",
                        format!(
                            "{spacing_m} m leaves fewer than 2 starts on the {perimeter} m boundary"
                        ),
                    ));
                }
            }
            Protocol::SeededEpisodes { episodes } => {
                if episodes == 0 {
                    return Err(c.fail("evaluation.protocol.episodes", "must be >= 1"));
                }
            }
        }
        let n = self.protocol_episodes();
        if n > limits::MAX_PROTOCOL_EPISODES {
            return Err(c.fail(
                "evaluation.protocol",
                format!(
                    "{n} test episodes; at most {}",
                    limits::MAX_PROTOCOL_EPISODES
                ),
            ));
        }
        let points = n as u64 * u64::from(self.episode.max_steps);
        if points > limits::MAX_PROTOCOL_POINTS {
            return Err(c.fail(
                "episode.max_steps",
                format!(
                    "{n} test episodes × {} steps = {points} recorded positions; at most {} \
                     (lower episode.max_steps or the protocol's size)",
                    self.episode.max_steps,
                    limits::MAX_PROTOCOL_POINTS
                ),
            ));
        }
        let floats = self.ppo.batch_size() as u64 * self.observation_dim() as u64;
        if floats > limits::MAX_BATCH_FLOATS {
            return Err(c.fail(
                "ppo.num_envs",
                format!(
                    "a batch of {} samples × {} observation values = {floats} floats; at most {}",
                    self.ppo.batch_size(),
                    self.observation_dim(),
                    limits::MAX_BATCH_FLOATS
                ),
            ));
        }
        Ok(())
    }
}

impl Experiment {
    /// The goal region and the start region must not lie wholly inside one obstacle's
    /// separation zone (obstacle grown by `safety.separation_m`): every episode would be a
    /// conflict. Both shapes are convex, so a region is inside when its extreme points are.
    fn check_reachable(&self, c: &Check) -> Result<()> {
        let sep = self.safety.separation_m;
        // Signed distance from `p` to the boundary of an obstacle's separation zone (the
        // obstacle grown by `sep`), negative inside; exact for the circle and for the
        // rectangle's rounded grown shape.
        let zone_distance = |o: &Obstacle, p: [f64; 2]| -> f64 {
            match o {
                Obstacle::Circle { center_m, radius_m } => {
                    (p[0] - center_m[0]).hypot(p[1] - center_m[1]) - radius_m - sep
                }
                Obstacle::Rectangle { x_m, y_m } => {
                    let dx = (x_m[0] - p[0]).max(p[0] - x_m[1]);
                    let dy = (y_m[0] - p[1]).max(p[1] - y_m[1]);
                    let outside = dx.max(0.0).hypot(dy.max(0.0));
                    outside + dx.max(dy).min(0.0) - sep
                }
            }
        };
        for (i, o) in self.obstacles.iter().enumerate() {
            // A disk lies inside a convex zone when its centre is at least its radius deep.
            let depth = -zone_distance(o, self.goal.position_m);
            let r = self.goal.radius_m;
            if depth >= r {
                return Err(c.fail(
                    "goal",
                    format!(
                        "the goal region lies inside obstacles[{i}]'s separation zone: no \
                         episode can reach it without a conflict"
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
                    return Err(c.fail(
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
                    return Err(c.fail(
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
