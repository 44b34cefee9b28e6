//! Several aircraft in one airspace: the `[[aircraft]]` list and the `[multi]` table of a
//! multi-agent scenario (files named `multi_…`). Each aircraft has its own start region and
//! goal, and is flown by the learning policy or by a classical controller; the scripted
//! `[[intruders]]` and the obstacles are shared. The environment is
//! [`crate::sim::multi_env::MultiEnv`].

use serde::{Deserialize, Serialize};

use crate::fields::Violation;
use crate::sim::scenario::{Scenario, Start};

/// Who flies an aircraft.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Control {
    /// The policy being trained or evaluated (one policy shared by every learner).
    #[default]
    Learner,
    /// The `straight` baseline: flies at its goal, ignores everything.
    Straight,
    /// The `velocity_obstacle` baseline: avoids, does not expect anyone to reciprocate.
    VelocityObstacle,
    /// The `orca` baseline (full responsibility toward aircraft that are not ORCA-flown).
    Orca,
}

impl Control {
    /// The words of the file, for the reference.
    pub const WORDS: &'static [&'static str] =
        &["learner", "straight", "velocity_obstacle", "orca"];

    /// The baseline's registry name (`None`: the learner).
    pub fn baseline(self) -> Option<&'static str> {
        match self {
            Control::Learner => None,
            Control::Straight => Some("straight"),
            Control::VelocityObstacle => Some("velocity_obstacle"),
            Control::Orca => Some("orca"),
        }
    }
}

/// One aircraft of a multi-agent scenario.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AircraftSpec {
    /// Where it starts: a box (uniform; equal bounds: a point), then moved by
    /// `multi.jitter_m` on each axis. Absent: the scenario's `[start]` box.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<StartBox>,
    /// Its goal's centre (m), moved by `multi.jitter_m` on each axis; the region's radius
    /// is `goal.radius_m`. Absent: `goal.position_m`.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "optional_pair"
    )]
    pub goal_m: Option<[f64; 2]>,
    /// Who flies it.
    #[serde(default)]
    pub control: Control,
}

/// A start region: uniform in a box.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StartBox {
    /// x range (m).
    #[serde(deserialize_with = "super::exactly_two")]
    pub x_m: [f64; 2],
    /// y range (m).
    #[serde(deserialize_with = "super::exactly_two")]
    pub y_m: [f64; 2],
}

fn optional_pair<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<[f64; 2]>, D::Error> {
    super::exactly_two(d).map(Some)
}

/// What a conflict between two aircraft, or with a hazard, ends.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum ConflictEnds {
    /// Nothing: it is paid for and counted, the aircraft flies on (the intruder cases' rule).
    #[default]
    Nothing,
    /// The aircraft in conflict: it terminates and leaves the airspace.
    Aircraft,
    /// The whole episode: every aircraft terminates.
    Episode,
}

impl ConflictEnds {
    /// The words of the file, for the reference.
    pub const WORDS: &'static [&'static str] = &["nothing", "aircraft", "episode"];
}

/// The `[multi]` table.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Multi {
    /// Starts and goals move by a uniform offset in ±`jitter_m` on each axis per episode
    /// (0: the regions as listed), so that seeded episode sets differ.
    pub jitter_m: f64,
    /// What a conflict ends (`safety.conflict_terminates` must be false in a multi-agent
    /// scenario: this field says it).
    pub conflict_ends: ConflictEnds,
    /// Each intruder slot of the observation gets an eighth value: 1 for a learning
    /// aircraft, 0 for a scripted intruder or a baseline-flown aircraft.
    pub learner_feature: bool,
}

impl Default for Multi {
    /// No jitter, conflicts end nothing, no learner feature.
    fn default() -> Self {
        Multi {
            jitter_m: 0.0,
            conflict_ends: ConflictEnds::Nothing,
            learner_feature: false,
        }
    }
}

fn fail(field: impl Into<String>, message: impl Into<String>) -> Violation {
    Violation {
        field: field.into(),
        message: message.into(),
    }
}

/// Values of the global state per aircraft: position (2), velocity (2), goal (2), flying.
pub const STATE_PER_AIRCRAFT: usize = 7;
/// Values of the global state per scripted intruder: position (2), velocity (2).
pub const STATE_PER_INTRUDER: usize = 4;

impl Scenario {
    /// Whether this is a multi-agent scenario (it lists `[[aircraft]]`).
    pub fn is_multi(&self) -> bool {
        !self.aircraft.is_empty()
    }

    /// The `[multi]` table (its defaults where absent).
    pub fn multi_settings(&self) -> Multi {
        self.multi.clone().unwrap_or_default()
    }

    /// Aircraft flown by the learning policy.
    pub fn learner_count(&self) -> usize {
        self.aircraft
            .iter()
            .filter(|a| a.control == Control::Learner)
            .count()
    }

    /// Length of MAPPO's global state ([`crate::sim::MultiEnv::global_state`]):
    /// [`STATE_PER_AIRCRAFT`] values per aircraft, [`STATE_PER_INTRUDER`] per scripted
    /// intruder.
    pub fn global_state_dim(&self) -> usize {
        STATE_PER_AIRCRAFT * self.aircraft.len() + STATE_PER_INTRUDER * self.intruders.len()
    }

    /// Aircraft `i`'s start box before jitter.
    pub fn aircraft_start(&self, i: usize) -> StartBox {
        match (self.aircraft[i].start, &self.start) {
            (Some(b), _) => b,
            (None, Start::Box { x_m, y_m }) => StartBox {
                x_m: *x_m,
                y_m: *y_m,
            },
            // Validation refuses a boundary start without per-aircraft boxes.
            (None, Start::Boundary { .. }) => StartBox {
                x_m: self.map.x_m,
                y_m: self.map.y_m,
            },
        }
    }

    /// Aircraft `i`'s goal centre before jitter.
    pub fn aircraft_goal(&self, i: usize) -> [f64; 2] {
        self.aircraft[i].goal_m.unwrap_or(self.goal.position_m)
    }

    /// The consistency of a multi-agent scenario: a learner, start regions apart by more
    /// than the separation standard (after jitter), starts and goals inside the map, the
    /// conflict rule said once, no per-step disturbance and no distributions (not flown
    /// with several aircraft), and the `[multi]` table only with aircraft.
    pub(crate) fn check_multi(&self) -> Result<(), Violation> {
        if !self.is_multi() {
            if self.multi.is_some() {
                return Err(fail(
                    "multi",
                    "[multi] applies to a scenario that lists [[aircraft]], and this one has none",
                ));
            }
            return Ok(());
        }
        if self.learner_count() == 0 {
            return Err(fail(
                "aircraft",
                "no aircraft has control = \"learner\": a multi-agent scenario needs at least \
                 one learning aircraft",
            ));
        }
        if self.safety.conflict_terminates {
            return Err(fail(
                "safety.conflict_terminates",
                "must be false with [[aircraft]]: multi.conflict_ends says what a conflict ends",
            ));
        }
        if !self.disturbance.is_off() {
            return Err(fail(
                "disturbance",
                "per-step disturbances are not flown with [[aircraft]]",
            ));
        }
        if !self.randomize.is_empty() || self.curriculum.is_some() {
            return Err(fail(
                "aircraft",
                "distributions and curricula are not flown with [[aircraft]] (use \
                 multi.jitter_m for per-episode variation)",
            ));
        }
        if self.spawn.intruder_count.is_some() || self.spawn.obstacle_count.is_some() {
            return Err(fail(
                "spawn",
                "intruder_count and obstacle_count are not flown with [[aircraft]]",
            ));
        }
        let m = self.multi_settings();
        if let Start::Boundary { .. } = self.start
            && self.aircraft.iter().any(|a| a.start.is_none())
        {
            return Err(fail(
                "aircraft",
                "with a boundary [start] every aircraft needs its own start box",
            ));
        }
        let inside = |p: [f64; 2]| {
            p[0] >= self.map.x_m[0]
                && p[0] <= self.map.x_m[1]
                && p[1] >= self.map.y_m[0]
                && p[1] <= self.map.y_m[1]
        };
        let j = m.jitter_m;
        let sep = self.safety.separation_m;
        let boxes: Vec<StartBox> = (0..self.aircraft.len())
            .map(|i| {
                let b = self.aircraft_start(i);
                StartBox {
                    x_m: [b.x_m[0] - j, b.x_m[1] + j],
                    y_m: [b.y_m[0] - j, b.y_m[1] + j],
                }
            })
            .collect();
        for (i, b) in boxes.iter().enumerate() {
            if !inside([b.x_m[0], b.y_m[0]]) || !inside([b.x_m[1], b.y_m[1]]) {
                return Err(fail(
                    format!("aircraft[{i}].start"),
                    format!(
                        "the start region (± multi.jitter_m = {j} m) lies partly outside the map"
                    ),
                ));
            }
            let g = self.aircraft_goal(i);
            if !inside([g[0] - j, g[1] - j]) || !inside([g[0] + j, g[1] + j]) {
                return Err(fail(
                    format!("aircraft[{i}].goal_m"),
                    format!("the goal (± multi.jitter_m = {j} m) lies partly outside the map"),
                ));
            }
        }
        for (a, ba) in boxes.iter().enumerate() {
            for (b, bb) in boxes.iter().enumerate().skip(a + 1) {
                // The closest two points of the boxes can be.
                let dx = (bb.x_m[0] - ba.x_m[1]).max(ba.x_m[0] - bb.x_m[1]).max(0.0);
                let dy = (bb.y_m[0] - ba.y_m[1]).max(ba.y_m[0] - bb.y_m[1]).max(0.0);
                if dx.hypot(dy) < sep {
                    return Err(fail(
                        format!("aircraft[{b}].start"),
                        format!(
                            "its start region (± multi.jitter_m) comes within {:.1} m of \
                             aircraft[{a}]'s, inside the {sep} m separation \
                             (safety.separation_m): episodes could begin in conflict",
                            dx.hypot(dy)
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}
