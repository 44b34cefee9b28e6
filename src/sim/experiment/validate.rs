//! Validation of an experiment: every value's range and the consistency between sections,
//! reported against the file and the dotted field.

use crate::error::{Error, Result};
use crate::sim::experiment::{Experiment, Obstacle, Protocol, Start, Uncertainty};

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
    fn finite(&self, field: &str, v: f64) -> Result<()> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(self.fail(field, format!("{v} is not a finite number")))
        }
    }
    fn positive(&self, field: &str, v: f64) -> Result<()> {
        self.finite(field, v)?;
        if v > 0.0 {
            Ok(())
        } else {
            Err(self.fail(field, format!("must be > 0, got {v}")))
        }
    }
    fn non_negative(&self, field: &str, v: f64) -> Result<()> {
        self.finite(field, v)?;
        if v >= 0.0 {
            Ok(())
        } else {
            Err(self.fail(field, format!("must be >= 0, got {v}")))
        }
    }
    fn range(&self, field: &str, r: [f64; 2], strict: bool) -> Result<()> {
        self.finite(field, r[0])?;
        self.finite(field, r[1])?;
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
        c.positive("dynamics.dt_s", d.dt_s)?;
        c.non_negative("dynamics.initial_speed_mps", d.initial_speed_mps)?;
        c.positive("dynamics.max_turn_deg", d.max_turn_deg)?;
        if d.max_turn_deg > 180.0 {
            return Err(c.fail("dynamics.max_turn_deg", "must be <= 180"));
        }
        c.range("dynamics.speed_range_mps", d.speed_range_mps, true)?;
        c.non_negative("dynamics.speed_range_mps", d.speed_range_mps[0])?;

        c.range("map.x_m", self.map.x_m, true)?;
        c.range("map.y_m", self.map.y_m, true)?;
        let inside = |p: [f64; 2]| {
            p[0] >= self.map.x_m[0]
                && p[0] <= self.map.x_m[1]
                && p[1] >= self.map.y_m[0]
                && p[1] <= self.map.y_m[1]
        };
        c.finite("goal.position_m", self.goal.position_m[0])?;
        c.finite("goal.position_m", self.goal.position_m[1])?;
        if !inside(self.goal.position_m) {
            return Err(c.fail("goal.position_m", "goal lies outside the map"));
        }
        c.positive("goal.radius_m", self.goal.radius_m)?;

        match &self.start {
            Start::Boundary { grid_m } => c.positive("start.grid_m", *grid_m)?,
            Start::Box { x_m, y_m } => {
                c.range("start.x_m", *x_m, false)?;
                c.range("start.y_m", *y_m, false)?;
                if !inside([x_m[0], y_m[0]]) || !inside([x_m[1], y_m[1]]) {
                    return Err(c.fail("start", "start box lies (partly) outside the map"));
                }
            }
        }

        for (i, o) in self.obstacles.iter().enumerate() {
            let f = format!("obstacles[{i}]");
            let (lo, hi) = match o {
                Obstacle::Circle { center_m, radius_m } => {
                    c.finite(&format!("{f}.center_m"), center_m[0])?;
                    c.finite(&format!("{f}.center_m"), center_m[1])?;
                    c.positive(&format!("{f}.radius_m"), *radius_m)?;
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
            c.non_negative(&format!("{f}.speed_mps"), s.speed_mps)?;
        }
        c.non_negative(
            "spawn.min_intruder_distance_m",
            self.spawn.min_intruder_distance_m,
        )?;
        crate::sim::spawn::check(self).map_err(|m| c.fail("spawn.min_intruder_distance_m", m))?;

        c.non_negative("safety.separation_m", self.safety.separation_m)?;

        if let Uncertainty::PositionRing {
            probability,
            radius_m,
        } = self.uncertainty
        {
            c.finite("uncertainty.probability", probability)?;
            if !(0.0..=1.0).contains(&probability) {
                return Err(c.fail("uncertainty.probability", "must be within [0, 1]"));
            }
            c.non_negative("uncertainty.radius_m", radius_m)?;
        }

        let o = &self.observation;
        c.positive("observation.goal_distance_scale_m", o.goal_distance_scale_m)?;
        c.positive("observation.velocity_scale_mps", o.velocity_scale_mps)?;
        c.positive(
            "observation.obstacle_position_scale_m",
            o.obstacle_position_scale_m,
        )?;
        c.positive(
            "observation.obstacle_distance_scale_m",
            o.obstacle_distance_scale_m,
        )?;
        c.positive(
            "observation.intruder_position_scale_m",
            o.intruder_position_scale_m,
        )?;
        c.positive(
            "observation.intruder_distance_scale_m",
            o.intruder_distance_scale_m,
        )?;

        let r = &self.reward;
        c.positive("reward.length_unit_m", r.length_unit_m)?;
        c.positive("reward.scale", r.scale)?;
        for (f, v) in [
            ("reward.goal", r.goal),
            ("reward.c_g", r.c_g),
            ("reward.c_0", r.c_0),
            ("reward.c_1", r.c_1),
            ("reward.c_3", r.c_3),
        ] {
            c.finite(f, v)?;
        }
        c.non_negative("reward.conflict", r.conflict)?;
        c.non_negative("reward.c_2", r.c_2)?;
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
        if self.episode.max_steps == 0 {
            return Err(c.fail("episode.max_steps", "must be >= 1"));
        }
        match self.evaluation.protocol {
            Protocol::BoundaryStarts { spacing_m } => {
                c.positive("evaluation.protocol.spacing_m", spacing_m)?;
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
        if let Some(k) = self.evaluation.paper_successes {
            let n = self.protocol_episodes();
            if k as usize > n {
                return Err(c.fail(
                    "evaluation.paper_successes",
                    format!("{k} is more than the protocol's {n} episodes"),
                ));
            }
        }
        Ok(())
    }
}
