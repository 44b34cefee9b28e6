//! Scenarios: the world of one case — map, goal, start, obstacles, intruders, dynamics,
//! safety, uncertainty, observation, reward, episode cap and test protocol. An experiment
//! file ([`crate::experiment`]) is a scenario plus the training configuration; this layer
//! knows only the scenario.
//!
//! Units in files and in the API are metres, seconds and degrees. The paper's reward
//! coefficients assume its 10 m pixel: that is the explicit field [`Reward::length_unit_m`].

mod fields;
pub mod multi;
pub mod random;
mod validate;

use serde::{Deserialize, Serialize};

pub use fields::FIELDS;
pub use multi::StartBox;
pub use validate::limits;

/// Everything that defines one case's world: dynamics, safety, reward, episode cap,
/// evaluation. The top-level tables of an experiment file other than `[algorithm]`,
/// `[network]`, `[run]` and `[baselines]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, equal to the file stem.
    pub name: String,
    /// One line shown by `workbench list`.
    pub summary: String,
    #[serde(default)]
    /// Point-mass kinematics.
    pub dynamics: Dynamics,
    /// The airspace rectangle.
    pub map: Map,
    /// Goal position and region.
    pub goal: Goal,
    /// Where training episodes start.
    pub start: Start,
    #[serde(default)]
    /// Static no-passing areas.
    pub obstacles: Vec<Obstacle>,
    #[serde(default)]
    /// Moving intruders' initial-condition distributions.
    pub intruders: Vec<IntruderSpec>,
    #[serde(default)]
    /// Rejection rule for intruder origins.
    pub spawn: Spawn,
    /// The aircraft of a multi-agent scenario, each with its start, goal and controller
    /// (empty: the paper's single ownship, flying `[start]` to `[goal]`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub aircraft: Vec<multi::AircraftSpec>,
    /// A multi-agent scenario's rules (absent: [`multi::Multi::default`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub multi: Option<multi::Multi>,
    /// Separation standard and what a conflict does.
    pub safety: Safety,
    #[serde(default)]
    /// Position uncertainty.
    pub uncertainty: Uncertainty,
    /// Per-step Gaussian disturbances (off by default): the probability model an
    /// assessment samples and searches (`workbench assess`).
    #[serde(default)]
    pub disturbance: Disturbance,
    /// The state representation's normalisation.
    pub observation: Observation,
    /// Reward coefficients.
    pub reward: Reward,
    /// Episode cap.
    pub episode: EpisodeLimit,
    /// Test protocol.
    pub evaluation: Evaluation,
    /// How the distributions widen over training (absent: as written from the start).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub curriculum: Option<random::Curriculum>,
    /// The fields that take a distribution per training episode ([`random`]); the typed
    /// fields hold their nominal values. Read from and written back into the fields' own
    /// places in the file ([`random::extract`], [`random::inline`]).
    #[serde(skip)]
    pub randomize: Vec<random::Randomized>,
}

impl Scenario {
    /// The top-level keys of a scenario (every field of [`Scenario`]), for telling a
    /// misspelt table from the training tables of an experiment file.
    pub const KEYS: &'static [&'static str] = &[
        "name",
        "summary",
        "dynamics",
        "map",
        "goal",
        "start",
        "obstacles",
        "intruders",
        "spawn",
        "aircraft",
        "multi",
        "safety",
        "uncertainty",
        "disturbance",
        "observation",
        "reward",
        "episode",
        "evaluation",
        "curriculum",
    ];
}

/// Point-mass kinematics (paper §3.2; experiments/README.md, "Shared dynamics").
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Dynamics {
    /// Integration step in seconds (the paper and the authors' code: 1 s).
    pub dt_s: f64,
    /// Speed at reset, and the constant speed when `speed_control` is off.
    pub initial_speed_mps: f64,
    /// Largest heading change per step: the action space A_h = [-30°, 30°] (paper eq. 9).
    /// Policy outputs in [-1, 1] map linearly onto it (the paper's text; the authors'
    /// intruder code uses 0.52 rad instead of π/6).
    pub max_turn_deg: f64,
    /// Whether the second action component commands the speed (deterministic-intruder case).
    pub speed_control: bool,
    /// Speed command range A_v = [0, 40] m/s (paper eq. 11), mapped from [-1, 1].
    #[serde(deserialize_with = "exactly_two")]
    pub speed_range_mps: [f64; 2],
    /// A constant wind (m/s, east and north): every aircraft drifts with it each step, the
    /// ownship's commanded heading and speed being through the air. None in the paper.
    #[serde(deserialize_with = "exactly_two")]
    pub wind_mps: [f64; 2],
}

impl Default for Dynamics {
    /// The paper's values: dt 1 s, 20 m/s, ±30° per step, no speed control, A_v = [0, 40] m/s,
    /// no wind.
    fn default() -> Self {
        Dynamics {
            dt_s: 1.0,
            initial_speed_mps: 20.0,
            max_turn_deg: 30.0,
            speed_control: false,
            speed_range_mps: [0.0, 40.0],
            wind_mps: [0.0, 0.0],
        }
    }
}

/// The airspace rectangle.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Map {
    /// x extent (m).
    #[serde(deserialize_with = "exactly_two")]
    pub x_m: [f64; 2],
    /// y extent (m).
    #[serde(deserialize_with = "exactly_two")]
    pub y_m: [f64; 2],
    /// Clamp the ownship's position to the map edges (the authors' static env does).
    pub clamp: bool,
}

impl Map {
    /// Length of the map's boundary (m).
    pub fn perimeter_m(&self) -> f64 {
        2.0 * (self.x_m[1] - self.x_m[0] + self.y_m[1] - self.y_m[0])
    }

    /// Points `spacing_m` apart along the boundary: the boundary protocol's episode count.
    pub fn boundary_points(&self, spacing_m: f64) -> usize {
        (self.perimeter_m() / spacing_m).round() as usize
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
/// The goal: a point and the region around it that ends an episode.
pub struct Goal {
    /// Goal position (m).
    #[serde(deserialize_with = "exactly_two")]
    pub position_m: [f64; 2],
    /// Goal state: within this distance of the goal (400 m static, 200 m intruders).
    pub radius_m: f64,
}

/// Where the ownship starts in training episodes (evaluation protocols may override it).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
pub enum Start {
    /// A uniformly chosen map edge, a uniform point on it snapped to a grid (paper §4.1:
    /// "an array of the integer type", i.e. the 10 m pixel grid).
    Boundary {
        /// Grid spacing along the edge (m).
        grid_m: f64,
    },
    /// Uniform in a box; equal bounds give a fixed origin.
    Box {
        /// x range (m).
        #[serde(deserialize_with = "exactly_two")]
        x_m: [f64; 2],
        /// y range (m).
        #[serde(deserialize_with = "exactly_two")]
        y_m: [f64; 2],
    },
}

/// A static no-passing area (fixed rapier collider).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, tag = "shape", rename_all = "snake_case")]
pub enum Obstacle {
    /// A disc.
    Circle {
        /// Centre (m).
        #[serde(deserialize_with = "exactly_two")]
        center_m: [f64; 2],
        /// Radius (m).
        radius_m: f64,
    },
    /// An axis-aligned rectangle.
    Rectangle {
        /// x range (m).
        #[serde(deserialize_with = "exactly_two")]
        x_m: [f64; 2],
        /// y range (m).
        #[serde(deserialize_with = "exactly_two")]
        y_m: [f64; 2],
    },
}

impl Obstacle {
    /// Centre of the shape: the P^i of the static state representation (paper eq. 6).
    pub fn center(&self) -> [f64; 2] {
        match self {
            Obstacle::Circle { center_m, .. } => *center_m,
            Obstacle::Rectangle { x_m, y_m } => [(x_m[0] + x_m[1]) / 2.0, (y_m[0] + y_m[1]) / 2.0],
        }
    }
}

/// One intruder's initial-condition distribution: uniform origin box and heading range, fixed
/// speed. Equal bounds make it deterministic. Headings are from +x, counter-clockwise.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct IntruderSpec {
    /// Origin x range (m).
    #[serde(deserialize_with = "exactly_two")]
    pub x_m: [f64; 2],
    /// Origin y range (m).
    #[serde(deserialize_with = "exactly_two")]
    pub y_m: [f64; 2],
    /// Heading range (degrees from +x, counter-clockwise).
    #[serde(deserialize_with = "exactly_two")]
    pub heading_deg: [f64; 2],
    /// Speed (m/s).
    pub speed_mps: f64,
}

/// Rejection rule for sampled intruder origins.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Spawn {
    /// Resample an intruder origin closer than this to the ownship's start or to the goal
    /// (the authors' intruder code uses 700 m). 0 disables the rule.
    pub min_intruder_distance_m: f64,
    /// Intruders per episode (absent: one per `[[intruders]]` entry). More than listed: the
    /// list repeats (intruder k flies entry k mod n's distributions, under the same rule).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub intruder_count: Option<u32>,
    /// Obstacles per episode: the first n listed (absent: all).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub obstacle_count: Option<u32>,
}

impl Default for Spawn {
    /// No rejection; every listed intruder and obstacle.
    fn default() -> Self {
        Spawn {
            min_intruder_distance_m: 0.0,
            intruder_count: None,
            obstacle_count: None,
        }
    }
}

/// Separation standard and what a conflict does.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Safety {
    /// Minimum separation (paper §3.3): 0 m deterministic static, 75 m with uncertainty,
    /// 150 m for intruders. Distance to an obstacle is to its boundary; to an intruder, to
    /// its position. With 0 the conflict is being inside (or on) an obstacle.
    pub separation_m: f64,
    /// Static cases end the episode on a conflict; intruder cases only pay for it.
    pub conflict_terminates: bool,
    /// The near-mid-air-collision radius of an assessment (absent: `separation_m`; see
    /// [`Safety::nmac_m`]).
    #[serde(default, skip_serializing_if = "Option::is_none", rename = "nmac_m")]
    pub nmac_radius_m: Option<f64>,
    /// The well-clear radius of an assessment (absent: see [`Safety::well_clear_m`]).
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        rename = "well_clear_m"
    )]
    pub well_clear_radius_m: Option<f64>,
}

impl Safety {
    /// What the well-clear default adds to the near-collision radius: the paper's intruder
    /// separation.
    pub const WELL_CLEAR_MARGIN_M: f64 = 150.0;

    /// The near-mid-air-collision (NMAC) radius: an episode whose closest approach to any
    /// hazard is below it (at or below, when it is 0: touching an obstacle) had an NMAC.
    /// Default: the separation standard. DO-365's NMAC volume is 500 ft (152.4 m)
    /// horizontally, about the paper's 150 m intruder separation; for the static cases the
    /// paper's own standard (entering an obstacle, or 75 m under position uncertainty).
    pub fn nmac_m(&self) -> f64 {
        self.nmac_radius_m.unwrap_or(self.separation_m)
    }

    /// The well-clear radius: a closest approach below it is a loss of well clear (LoWC).
    /// Default: the NMAC radius plus [`Safety::WELL_CLEAR_MARGIN_M`] (300 m for the
    /// intruder cases). The small-UAS well-clear distance of the literature (about
    /// 2,000 ft, 610 m) exceeds the paper's 700 m spawn rule and a third of its airspace:
    /// nearly every encounter would lose well clear before either aircraft could act.
    pub fn well_clear_m(&self) -> f64 {
        self.well_clear_radius_m
            .unwrap_or(self.nmac_m() + Self::WELL_CLEAR_MARGIN_M)
    }

    /// Whether a closest approach of `d` metres is within `radius` (at or below 0 for a
    /// zero radius, as the conflict rule).
    pub fn within(d: f64, radius: f64) -> bool {
        if radius > 0.0 { d < radius } else { d <= 0.0 }
    }
}

/// Per-step Gaussian disturbances of the world, each component independent and zero-mean,
/// so that every episode has a likelihood: after the ownship's step its position moves by
/// `N(0, σ_p²)` on each axis; before each intruder's step its heading turns by
/// `N(0, σ_h²)` and its speed changes by `N(0, σ_v²)` (kept at or above 0). All σ = 0
/// (the default, every paper case) draws nothing: the episodes are the undisturbed ones.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Disturbance {
    /// σ of each intruder's heading change per step (degrees).
    pub intruder_heading_sd_deg: f64,
    /// σ of each intruder's speed change per step (m/s).
    pub intruder_speed_sd_mps: f64,
    /// σ of the ownship's position change per step, on each axis (m).
    pub ownship_position_sd_m: f64,
}

impl Disturbance {
    /// The assessment's nominal model (`workbench assess`), fixed and not tuned per result:
    /// intruder heading σ = 2° and speed σ = 0.5 m/s per step, ownship position σ = 5 m
    /// per step.
    pub const NOMINAL: Disturbance = Disturbance {
        intruder_heading_sd_deg: 2.0,
        intruder_speed_sd_mps: 0.5,
        ownship_position_sd_m: 5.0,
    };

    /// No disturbance at all (the default).
    pub fn is_off(&self) -> bool {
        *self == Disturbance::default()
    }
}

/// Position uncertainty (paper §4.1.3).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
pub enum Uncertainty {
    /// Exact positions.
    None,
    /// With `probability` the next position is moved to a uniform point on the circle of
    /// `radius_m` around the exact one (paper: 10 %, 75 m).
    PositionRing {
        /// Chance per step of a position error.
        probability: f64,
        /// Size of the error (m).
        radius_m: f64,
    },
}

impl Uncertainty {
    /// The largest position error (m): the ring's radius, 0 with exact positions.
    pub fn max_error_m(&self) -> f64 {
        match self {
            Uncertainty::PositionRing { radius_m, .. } => *radius_m,
            Uncertainty::None => 0.0,
        }
    }
}

impl Default for Uncertainty {
    /// No uncertainty.
    fn default() -> Self {
        Uncertainty::None
    }
}

/// The state representation's normalisation (paper §3.1: "all the parameters are normalized").
/// The scales are the authors' code's, converted from px to metres.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Observation {
    /// Include the goal vector (g_x, g_y) in s0 (the intruder state, paper eq. 7).
    pub goal_vector: bool,
    /// Divides d_g and the goal vector (static: 400·√2 px; intruders: 200·√2 px).
    pub goal_distance_scale_m: f64,
    /// Divides every velocity (static: 2 px/step = 20 m/s; intruders: 4 px/step = 40 m/s).
    pub velocity_scale_mps: f64,
    /// Divides the obstacle centre's P_y (400 px).
    pub obstacle_position_scale_m: f64,
    /// Divides the distance to the obstacle centre (400·√2 px).
    pub obstacle_distance_scale_m: f64,
    /// Divides the intruder position (200 px).
    pub intruder_position_scale_m: f64,
    /// Divides the intruder distance d_i (15 px).
    pub intruder_distance_scale_m: f64,
    /// Intruder slots k of the observation: the k nearest intruders, in their listed order,
    /// empty slots padded ([`Observation::write`]). Absent: one slot per listed intruder
    /// (the paper's layout).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nearest_intruders: Option<u32>,
    /// Obstacle slots k: the k nearest obstacles (by centre), in their listed order.
    /// Absent: one per listed obstacle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nearest_obstacles: Option<u32>,
    /// The order the intruders are listed in, which is the order of their slots:
    /// `listed` (the default, the paper's), or `shuffled` — wherever the scenario's
    /// distributions are drawn (training; validation and test with `evaluation.randomized`),
    /// each episode lists its intruders in a fresh uniformly drawn order, so that no slot
    /// stands for one entry's spawn box and headings.
    #[serde(default, skip_serializing_if = "IntruderOrder::is_listed")]
    pub intruder_order: IntruderOrder,
}

/// The order of an episode's intruders, and so of their observation slots
/// (`observation.intruder_order`).
#[derive(
    Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum IntruderOrder {
    /// As the experiment file lists them (a fourth and fifth after the listed ones).
    #[default]
    Listed,
    /// A fresh uniform permutation of the listed order each randomised episode.
    Shuffled,
}

impl IntruderOrder {
    /// Whether this is the default, `listed` (not written back to a resolved file).
    pub fn is_listed(&self) -> bool {
        *self == IntruderOrder::Listed
    }
}

/// Reward coefficients of paper eq. 13 (static) and eq. 14 (intruders). Both are
/// `R = scale · goal` on the goal state, otherwise
/// `R = scale · (−c_g·d_g − c_0 + Σ_i c_1·(atan(c_2·(d_i − c_3)) − π/2) − conflict·[conflict])`,
/// with distances in units of `length_unit_m`, minus the smoothness penalty
/// `scale · (c_turn·|Δψ| + c_speed·|Δv|)` on every step. The equation itself lives in
/// `reward.rs`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Reward {
    /// The paper's pixel: its coefficients take distances in 10 m units.
    pub length_unit_m: f64,
    /// Paid on reaching the goal region (10 static, 1000 intruders), times `scale`.
    pub goal: f64,
    /// Subtracted on a conflict step (16 static, 180 intruders), times `scale`.
    pub conflict: f64,
    /// Goal-distance coefficient (per px).
    pub c_g: f64,
    /// Constant step cost.
    pub c_0: f64,
    /// Intruder term weight; 0 switches the arctan term off.
    #[serde(default)]
    pub c_1: f64,
    #[serde(default)]
    /// Slope of the arctan term (per px).
    pub c_2: f64,
    /// Distance (in `length_unit_m`) at which the arctan term is half-way.
    #[serde(default)]
    pub c_3: f64,
    /// Smoothness penalty per degree of heading change per step (0: none, the paper's).
    #[serde(default)]
    pub c_turn: f64,
    /// Smoothness penalty per m/s of speed change per step (0: none, the paper's).
    #[serde(default)]
    pub c_speed: f64,
    /// The distance (m) within which a step pays `conflict` (absent: the separation
    /// standard, the paper's): a berth beyond the standard that training pays for, as the
    /// velocity-obstacle planner keeps a buffer beyond it. At least `safety.separation_m`;
    /// what a protocol counts as a conflict stays at the standard ([`Reward::paid_radius_m`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub conflict_radius_m: Option<f64>,
    /// Multiplies every reward, goal included: the authors divide the intruder reward by 100.
    pub scale: f64,
}

/// Episode cap. It is a truncation applied outside the dynamics (Gymnasium's TimeLimit).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EpisodeLimit {
    /// Steps after which an episode is truncated.
    pub max_steps: u32,
}

/// Test protocol (paper §4.1: 160 boundary starts; §4.2: 500 episodes).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Evaluation {
    /// Which episodes are flown.
    pub protocol: Protocol,
    /// Seed of the evaluation episodes (intruder draws, position noise, sampled actions).
    pub seed: u64,
    /// Use the policy's mean action or a seeded sample from it.
    pub actions: ActionMode,
    /// The successes the paper reports on this protocol: the level a reproduction must
    /// reach (`workbench results`, `--test-curve`'s time to it). Absent for new scenarios;
    /// ignored where an override changed the protocol's size below it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paper_successes: Option<u32>,
    /// Validation and test episodes draw the scenario's distributions too (default: they
    /// fly the nominal scenario — the paper case's).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub randomized: bool,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
/// A test protocol.
pub enum Protocol {
    /// One episode from every point of the map boundary, `spacing_m` apart along it.
    BoundaryStarts {
        /// Distance between neighbouring starts along the boundary (m).
        spacing_m: f64,
    },
    /// `episodes` episodes with seeds `seed`, `seed + 1`, ….
    SeededEpisodes {
        /// Number of episodes.
        episodes: u32,
    },
}

/// How a policy acts in evaluation.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ActionMode {
    /// The Gaussian policy's mean.
    Mean,
    /// A seeded sample from the Gaussian policy.
    Sampled,
}

/// Exactly two numbers `[a, b]`: a longer or shorter array is an error naming its length
/// (toml would otherwise drop the extra elements of a fixed-size array).
fn exactly_two<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 2], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    <[f64; 2]>::try_from(v.as_slice())
        .map_err(|_| serde::de::Error::invalid_length(v.len(), &"exactly 2 numbers"))
}

impl Scenario {
    /// Episodes of the test protocol (160 for the paper's boundary starts).
    pub fn protocol_episodes(&self) -> usize {
        match self.evaluation.protocol {
            Protocol::BoundaryStarts { spacing_m } => self.map.boundary_points(spacing_m),
            Protocol::SeededEpisodes { episodes } => episodes as usize,
        }
    }

    /// Number of action components: heading, plus speed when speed control is on.
    pub fn action_dim(&self) -> usize {
        if self.dynamics.speed_control { 2 } else { 1 }
    }

    /// Length of the observation vector (paper eqs. 5–8): s0, then 2 per obstacle slot and
    /// 7 per intruder slot (8 with a multi-agent scenario's `multi.learner_feature`).
    pub fn observation_dim(&self) -> usize {
        self.intruder_slot_start() + self.intruder_slot_width() * self.intruder_slots()
    }

    /// Index of the first intruder slot's first value: after s0 and the obstacle slots.
    pub fn intruder_slot_start(&self) -> usize {
        let s0 = if self.observation.goal_vector { 5 } else { 3 };
        s0 + 2 * self.obstacle_slots()
    }

    /// Values per intruder slot: 7 (eq. 8), plus the learner feature when it is on.
    pub fn intruder_slot_width(&self) -> usize {
        7 + usize::from(self.is_multi() && self.multi_settings().learner_feature)
    }

    /// Intruders an episode flies at the nominal values: `spawn.intruder_count`, else one
    /// per listed entry.
    pub fn intruder_count(&self) -> usize {
        self.spawn
            .intruder_count
            .map_or(self.intruders.len(), |n| n as usize)
    }

    /// Obstacles an episode has at the nominal values.
    pub fn obstacle_count(&self) -> usize {
        self.spawn
            .obstacle_count
            .map_or(self.obstacles.len(), |n| n as usize)
    }

    /// The observation's intruder slots: `observation.nearest_intruders`, else one per
    /// listed intruder (so a count above the list flies the nearest of them in the paper's
    /// layout, and one below it pads) and, in a multi-agent scenario, one per other aircraft.
    pub fn intruder_slots(&self) -> usize {
        let traffic = self.intruders.len() + self.aircraft.len().saturating_sub(1);
        self.observation
            .nearest_intruders
            .map_or(traffic, |k| k as usize)
    }

    /// The observation's obstacle slots: `observation.nearest_obstacles`, else one per
    /// listed obstacle.
    pub fn obstacle_slots(&self) -> usize {
        self.observation
            .nearest_obstacles
            .map_or(self.obstacles.len(), |k| k as usize)
    }

    /// Whether an episode's world differs from the typed fields (counts to apply or
    /// distributions to draw): the environment then flies a copy ([`random::episode`]).
    pub fn varies(&self) -> bool {
        !self.randomize.is_empty()
            || self.spawn.intruder_count.is_some()
            || self.spawn.obstacle_count.is_some()
    }

    /// Applies `spawn.intruder_count` and `spawn.obstacle_count` to the lists (the counts
    /// are then cleared): intruders beyond the listed ones repeat the list, obstacles are
    /// the first n. Validation keeps the counts within what the lists allow.
    pub fn apply_counts(&mut self) {
        if let Some(n) = self.spawn.intruder_count.take() {
            let listed = self.intruders.clone();
            self.intruders = (0..n as usize)
                .filter_map(|k| listed.get(k % listed.len().max(1)).cloned())
                .collect();
        }
        if let Some(n) = self.spawn.obstacle_count.take() {
            self.obstacles.truncate(n as usize);
        }
    }

    /// The scenario an episode flies without drawing: the counts applied, the observation's
    /// slots fixed at this scenario's layout.
    pub fn nominal_episode(&self) -> Scenario {
        self.clone().nominal_episode_of(self)
    }

    /// This scenario (a copy of `base`, some fields drawn) as an episode flies it: no
    /// distributions, the counts applied, the observation's slots at `base`'s layout.
    pub(crate) fn nominal_episode_of(mut self, base: &Scenario) -> Scenario {
        self.randomize.clear();
        self.curriculum = None;
        self.apply_counts();
        self.observation.nearest_intruders = Some(base.intruder_slots() as u32);
        self.observation.nearest_obstacles = Some(base.obstacle_slots() as u32);
        self
    }
}
