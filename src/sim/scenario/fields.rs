//! Every field of a scenario with its unit and limit (the field table's scenario part, see
//! [`crate::fields`]). The consistency checks between fields (a goal inside the map, a start
//! outside every separation zone …) are in `validate.rs`.

use crate::fields::{Field, Limit, Real};
use crate::sim::scenario::limits::*;

const LENGTH: Real = Real::Magnitude(MAX_LENGTH_M);
const POSITIVE_LENGTH: Real = Real::AtLeast(MIN_LENGTH_M, MAX_LENGTH_M);
const NON_NEGATIVE_LENGTH: Real = Real::AtLeast(0.0, MAX_LENGTH_M);
const SPEED: Real = Real::Within(0.0, MAX_SPEED_MPS);
const SPEED_COMPONENT: Real = Real::Magnitude(MAX_SPEED_MPS);
const COEFFICIENT: Real = Real::Magnitude(MAX_COEFFICIENT);
const fn range(strict: bool) -> Limit {
    Limit::Interval {
        each: LENGTH,
        strict,
    }
}
const fn f(path: &'static str, unit: &'static str, limit: Limit, doc: &'static str) -> Field {
    Field::new(path, unit, limit, doc)
}
const fn real(r: Real) -> Limit {
    Limit::Real(r)
}

/// The scenario's fields, top-level tables in file order.
pub const FIELDS: &[Field] = &[
    f(
        "name",
        "-",
        Limit::Text,
        "short name, equal to the file stem",
    ),
    f(
        "summary",
        "-",
        Limit::AnyText,
        "one line shown by `workbench list`",
    ),
    // [dynamics]
    f(
        "dynamics.dt_s",
        "s",
        real(Real::Within(DT_S[0], DT_S[1])),
        "integration step",
    ),
    f(
        "dynamics.initial_speed_mps",
        "m/s",
        real(SPEED),
        "speed at reset; the constant speed without speed control",
    ),
    f(
        "dynamics.max_turn_deg",
        "deg",
        real(Real::Within(1.0e-3, 180.0)),
        "largest heading change per step: A_h = [-max, max] (paper eq. 9)",
    ),
    f(
        "dynamics.speed_control",
        "-",
        Limit::Flag,
        "the second action component commands the speed",
    ),
    f(
        "dynamics.speed_range_mps",
        "m/s",
        Limit::Interval {
            each: SPEED,
            strict: true,
        },
        "speed command range A_v (paper eq. 11), mapped from [-1, 1]",
    ),
    f(
        "dynamics.wind_mps",
        "m/s",
        Limit::Point(SPEED_COMPONENT),
        "constant wind (east, north) every aircraft drifts with (absent: calm)",
    ),
    // [map]
    f("map.x_m", "m", range(true), "x extent of the airspace"),
    f("map.y_m", "m", range(true), "y extent of the airspace"),
    f(
        "map.clamp",
        "-",
        Limit::Flag,
        "clamp the ownship's position to the map edges",
    ),
    // [goal]
    f(
        "goal.position_m",
        "m",
        Limit::Point(LENGTH),
        "goal position (inside the map)",
    ),
    f(
        "goal.radius_m",
        "m",
        real(POSITIVE_LENGTH),
        "goal region: an episode ends within this distance of the goal",
    ),
    // [start]
    f(
        "start.kind",
        "-",
        Limit::Choice(&["boundary", "box"]),
        "where training episodes start: a random map edge, or a box",
    ),
    f(
        "start.grid_m",
        "m",
        real(POSITIVE_LENGTH),
        "boundary starts: grid spacing along the edge",
    ),
    f(
        "start.x_m",
        "m",
        range(false),
        "box starts: x range (equal bounds: a fixed origin)",
    ),
    f("start.y_m", "m", range(false), "box starts: y range"),
    // [[obstacles]]
    f(
        "obstacles",
        "-",
        Limit::Count(MAX_HAZARDS),
        "static no-passing areas",
    ),
    f(
        "obstacles[].shape",
        "-",
        Limit::Choice(&["circle", "rectangle"]),
        "the obstacle's shape",
    ),
    f(
        "obstacles[].center_m",
        "m",
        Limit::Point(LENGTH),
        "circle: centre",
    ),
    f(
        "obstacles[].radius_m",
        "m",
        real(POSITIVE_LENGTH),
        "circle: radius",
    ),
    f("obstacles[].x_m", "m", range(true), "rectangle: x range"),
    f("obstacles[].y_m", "m", range(true), "rectangle: y range"),
    // [[intruders]]
    f(
        "intruders",
        "-",
        Limit::Count(MAX_HAZARDS),
        "moving intruders' initial-condition distributions",
    ),
    f(
        "intruders[].x_m",
        "m",
        range(false),
        "origin x range (uniform)",
    ),
    f(
        "intruders[].y_m",
        "m",
        range(false),
        "origin y range (uniform)",
    ),
    f(
        "intruders[].heading_deg",
        "deg",
        range(false),
        "heading range (from +x, counter-clockwise; uniform)",
    ),
    f("intruders[].speed_mps", "m/s", real(SPEED), "speed"),
    // [spawn]
    f(
        "spawn.min_intruder_distance_m",
        "m",
        real(NON_NEGATIVE_LENGTH),
        "redraw an intruder origin closer than this to the start or the goal (0: off)",
    ),
    f(
        "spawn.intruder_count",
        "-",
        Limit::Int(0, MAX_HAZARDS as i64),
        "intruders per episode; more than listed repeat the list (absent: one per entry)",
    ),
    f(
        "spawn.obstacle_count",
        "-",
        Limit::Int(0, MAX_HAZARDS as i64),
        "obstacles per episode: the first n listed (absent: all)",
    ),
    // [[aircraft]]
    f(
        "aircraft",
        "-",
        Limit::Count(MAX_AIRCRAFT),
        "a multi-agent scenario's aircraft, each with its start, goal and controller (absent: the single ownship)",
    ),
    f(
        "aircraft[].start.x_m",
        "m",
        range(false),
        "start box: x range (uniform; absent box: the scenario's [start])",
    ),
    f(
        "aircraft[].start.y_m",
        "m",
        range(false),
        "start box: y range",
    ),
    f(
        "aircraft[].goal_m",
        "m",
        Limit::Point(LENGTH),
        "goal centre, region radius goal.radius_m (absent: goal.position_m)",
    ),
    f(
        "aircraft[].control",
        "-",
        Limit::Choice(super::multi::Control::WORDS),
        "who flies it: the learning policy, or a baseline (default: learner)",
    ),
    // [multi]
    f(
        "multi.jitter_m",
        "m",
        real(NON_NEGATIVE_LENGTH),
        "starts and goals move by a uniform offset within ± this on each axis per episode (0: none)",
    ),
    f(
        "multi.conflict_ends",
        "-",
        Limit::Choice(super::multi::ConflictEnds::WORDS),
        "what a conflict ends: nothing, the aircraft in conflict, or the episode",
    ),
    f(
        "multi.learner_feature",
        "-",
        Limit::Flag,
        "each intruder slot gets an eighth value: 1 for a learning aircraft, 0 otherwise",
    ),
    // [safety]
    f(
        "safety.separation_m",
        "m",
        real(NON_NEGATIVE_LENGTH),
        "minimum separation (paper §3.3); to an obstacle's boundary, to an intruder's position",
    ),
    f(
        "safety.conflict_terminates",
        "-",
        Limit::Flag,
        "a conflict ends the episode (static cases) or is only paid for (intruder cases)",
    ),
    f(
        "safety.nmac_m",
        "m",
        real(NON_NEGATIVE_LENGTH),
        "assessments: near-mid-air-collision radius (absent: separation_m; DO-365's 500 ft ≈ 150 m)",
    ),
    f(
        "safety.well_clear_m",
        "m",
        real(NON_NEGATIVE_LENGTH),
        "assessments: well-clear radius (absent: nmac_m + 150 m), at least nmac_m",
    ),
    // [uncertainty]
    f(
        "uncertainty.kind",
        "-",
        Limit::Choice(&["none", "position_ring"]),
        "position uncertainty (paper §4.1.3)",
    ),
    f(
        "uncertainty.probability",
        "-",
        real(Real::Within(0.0, 1.0)),
        "position_ring: chance per step of a position error",
    ),
    f(
        "uncertainty.radius_m",
        "m",
        real(NON_NEGATIVE_LENGTH),
        "position_ring: size of the error",
    ),
    // [disturbance]
    f(
        "disturbance.intruder_heading_sd_deg",
        "deg",
        real(Real::Within(0.0, 90.0)),
        "σ of each intruder's heading change per step (0: off)",
    ),
    f(
        "disturbance.intruder_speed_sd_mps",
        "m/s",
        real(SPEED),
        "σ of each intruder's speed change per step (0: off)",
    ),
    f(
        "disturbance.ownship_position_sd_m",
        "m",
        real(NON_NEGATIVE_LENGTH),
        "σ of the ownship's position change per step, each axis (0: off)",
    ),
    // [observation]
    f(
        "observation.goal_vector",
        "-",
        Limit::Flag,
        "include the goal vector (g_x, g_y) in s0 (paper eq. 7)",
    ),
    f(
        "observation.goal_distance_scale_m",
        "m",
        real(POSITIVE_LENGTH),
        "divides d_g and the goal vector",
    ),
    f(
        "observation.velocity_scale_mps",
        "m/s",
        real(Real::Within(MIN_LENGTH_M, MAX_SPEED_MPS)),
        "divides every velocity",
    ),
    f(
        "observation.obstacle_position_scale_m",
        "m",
        real(POSITIVE_LENGTH),
        "divides the obstacle centre's P_y",
    ),
    f(
        "observation.obstacle_distance_scale_m",
        "m",
        real(POSITIVE_LENGTH),
        "divides the distance to the obstacle centre",
    ),
    f(
        "observation.intruder_position_scale_m",
        "m",
        real(POSITIVE_LENGTH),
        "divides the intruder position",
    ),
    f(
        "observation.intruder_distance_scale_m",
        "m",
        real(POSITIVE_LENGTH),
        "divides the intruder distance d_i",
    ),
    f(
        "observation.nearest_intruders",
        "-",
        Limit::Int(0, MAX_HAZARDS as i64),
        "intruder slots: the k nearest, in listed order, empty ones padded (absent: one per listed intruder)",
    ),
    f(
        "observation.nearest_obstacles",
        "-",
        Limit::Int(0, MAX_HAZARDS as i64),
        "obstacle slots: the k nearest by centre, in listed order (absent: one per listed obstacle)",
    ),
    f(
        "observation.intruder_order",
        "-",
        Limit::Choice(&["listed", "shuffled"]),
        "the intruders' (and their slots') order: as listed, or drawn afresh each randomised episode",
    ),
    // [reward]
    f(
        "reward.length_unit_m",
        "m",
        real(Real::Within(SCALE[0], SCALE[1])),
        "the paper's pixel: its coefficients take distances in these units",
    ),
    f(
        "reward.goal",
        "-",
        real(COEFFICIENT),
        "paid on reaching the goal region, times scale",
    ),
    f(
        "reward.conflict",
        "-",
        real(Real::Within(0.0, MAX_COEFFICIENT)),
        "subtracted on a conflict step, times scale",
    ),
    f(
        "reward.c_g",
        "1/length unit",
        real(COEFFICIENT),
        "goal-distance coefficient (paper eqs. 13-14)",
    ),
    f("reward.c_0", "-", real(COEFFICIENT), "constant step cost"),
    f(
        "reward.c_1",
        "-",
        real(COEFFICIENT),
        "intruder arctan term weight (0: off)",
    ),
    f(
        "reward.c_2",
        "1/length unit",
        real(Real::Within(0.0, MAX_COEFFICIENT)),
        "slope of the arctan term",
    ),
    f(
        "reward.c_3",
        "length unit",
        real(COEFFICIENT),
        "distance at which the arctan term is half-way",
    ),
    f(
        "reward.c_turn",
        "1/deg",
        real(Real::AtLeast(0.0, MAX_COEFFICIENT)),
        "smoothness penalty per degree of heading change per step (absent: 0, the paper's)",
    ),
    f(
        "reward.c_speed",
        "1/(m/s)",
        real(Real::AtLeast(0.0, MAX_COEFFICIENT)),
        "smoothness penalty per m/s of speed change per step (absent: 0, the paper's)",
    ),
    f(
        "reward.conflict_radius_m",
        "m",
        real(NON_NEGATIVE_LENGTH),
        "a step this close to a hazard pays conflict (absent: safety.separation_m); at least it, the protocols count at the standard",
    ),
    f(
        "reward.scale",
        "-",
        real(Real::Within(SCALE[0], SCALE[1])),
        "multiplies every reward, goal included",
    ),
    // [episode]
    f(
        "episode.max_steps",
        "steps",
        Limit::Int(1, MAX_EPISODE_STEPS as i64),
        "steps after which an episode is truncated",
    ),
    // [evaluation]
    f(
        "evaluation.protocol.kind",
        "-",
        Limit::Choice(&["boundary_starts", "seeded_episodes"]),
        "the test protocol",
    ),
    f(
        "evaluation.protocol.spacing_m",
        "m",
        real(POSITIVE_LENGTH),
        "boundary_starts: distance between neighbouring starts along the boundary",
    ),
    f(
        "evaluation.protocol.episodes",
        "episodes",
        Limit::Int(1, u32::MAX as i64),
        "seeded_episodes: number of episodes",
    ),
    f(
        "evaluation.seed",
        "-",
        Limit::Int(0, i64::MAX),
        "seed of the evaluation episodes",
    ),
    f(
        "evaluation.actions",
        "-",
        Limit::Choice(&["mean", "sampled"]),
        "act with the policy's mean or a seeded sample",
    ),
    f(
        "evaluation.paper_successes",
        "episodes",
        Limit::Int(0, u32::MAX as i64),
        "the successes the paper reports on this protocol (optional)",
    ),
    f(
        "evaluation.randomized",
        "-",
        Limit::Flag,
        "validation and test episodes draw the distributions too (default: the nominal case)",
    ),
    // [curriculum]
    f(
        "curriculum.start",
        "-",
        Limit::UNIT,
        "fraction of the training steps at which the distributions start widening",
    ),
    f(
        "curriculum.end",
        "-",
        Limit::UNIT,
        "fraction of the training steps by which they are as wide as written",
    ),
    f(
        "curriculum.initial",
        "-",
        Limit::UNIT,
        "width before the start (0: the nominal scenario; default 0)",
    ),
];
