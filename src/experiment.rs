//! Experiment files: one TOML file per paper case, parsed into [`Experiment`], overridable
//! field by field from the command line (`--set reward.c_g=0.01`) and validated before any work.
//!
//! Units in files and in the API are metres, seconds and degrees. The paper's reward
//! coefficients assume its 10 m pixel: that is the explicit field [`Reward::length_unit_m`].

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The experiment files shipped in `experiments/`, compiled into the binary so that every
/// paper case runs from any working directory.
pub const BUILTIN: &[(&str, &str)] = &[
    (
        "static_circle",
        include_str!("../experiments/static_circle.toml"),
    ),
    (
        "static_rect",
        include_str!("../experiments/static_rect.toml"),
    ),
    (
        "static_circle_noisy_position",
        include_str!("../experiments/static_circle_noisy_position.toml"),
    ),
    (
        "static_circle_inflated",
        include_str!("../experiments/static_circle_inflated.toml"),
    ),
    (
        "moving_stochastic",
        include_str!("../experiments/moving_stochastic.toml"),
    ),
    (
        "moving_deterministic",
        include_str!("../experiments/moving_deterministic.toml"),
    ),
];

/// Everything that defines one case: world, dynamics, safety, reward, episode cap, evaluation.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    /// Short name, equal to the file stem.
    pub name: String,
    /// One line shown by `workbench list`.
    pub summary: String,
    #[serde(default)]
    pub dynamics: Dynamics,
    pub map: Map,
    pub goal: Goal,
    pub start: Start,
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
    #[serde(default)]
    pub intruders: Vec<IntruderSpec>,
    #[serde(default)]
    pub spawn: Spawn,
    pub safety: Safety,
    #[serde(default)]
    pub uncertainty: Uncertainty,
    pub observation: Observation,
    pub reward: Reward,
    pub episode: Episode,
    pub evaluation: Evaluation,
    /// PPO schedule; absent fields take Baselines' defaults (`PpoConfig::default`).
    #[serde(default)]
    pub ppo: crate::ppo::PpoConfig,
}

/// Point-mass kinematics (paper §3.2, paper-facts "Shared dynamics").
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
    pub speed_range_mps: [f64; 2],
}

impl Default for Dynamics {
    /// The paper's values: dt 1 s, 20 m/s, ±30° per step, no speed control, A_v = [0, 40] m/s.
    fn default() -> Self {
        Dynamics {
            dt_s: 1.0,
            initial_speed_mps: 20.0,
            max_turn_deg: 30.0,
            speed_control: false,
            speed_range_mps: [0.0, 40.0],
        }
    }
}

/// The airspace rectangle.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Map {
    pub x_m: [f64; 2],
    pub y_m: [f64; 2],
    /// Clamp the ownship's position to the map edges (the authors' static env does).
    pub clamp: bool,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Goal {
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
    Boundary { grid_m: f64 },
    /// Uniform in a box; equal bounds give a fixed origin.
    Box { x_m: [f64; 2], y_m: [f64; 2] },
}

/// A static no-passing area (fixed rapier collider).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, tag = "shape", rename_all = "snake_case")]
pub enum Obstacle {
    Circle { center_m: [f64; 2], radius_m: f64 },
    Rectangle { x_m: [f64; 2], y_m: [f64; 2] },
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
    pub x_m: [f64; 2],
    pub y_m: [f64; 2],
    pub heading_deg: [f64; 2],
    pub speed_mps: f64,
}

/// Rejection rule for sampled intruder origins.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Spawn {
    /// Resample an intruder origin closer than this to the ownship's start or to the goal
    /// (the authors' intruder code uses 700 m). 0 disables the rule.
    pub min_intruder_distance_m: f64,
}

impl Default for Spawn {
    /// No rejection.
    fn default() -> Self {
        Spawn {
            min_intruder_distance_m: 0.0,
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
}

/// Position uncertainty (paper §4.1.3).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
pub enum Uncertainty {
    None,
    /// With `probability` the next position is moved to a uniform point on the circle of
    /// `radius_m` around the exact one (paper: 10 %, 75 m).
    PositionRing {
        probability: f64,
        radius_m: f64,
    },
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
}

/// Reward coefficients of paper eq. 13 (static) and eq. 14 (intruders). Both are
/// `R = scale · goal` on the goal state, otherwise
/// `R = scale · (−c_g·d_g − c_0 + Σ_i c_1·(atan(c_2·(d_i − c_3)) − π/2) − conflict·[conflict])`,
/// with distances in units of `length_unit_m`. The equation itself lives in `reward.rs`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Reward {
    /// The paper's pixel: its coefficients take distances in 10 m units.
    pub length_unit_m: f64,
    /// Paid on reaching the goal region (10 static, 1000 intruders), times `scale`.
    pub goal: f64,
    /// Subtracted on a conflict step (16 static, 180 intruders), times `scale`.
    pub conflict: f64,
    pub c_g: f64,
    pub c_0: f64,
    /// Intruder term weight; 0 switches the arctan term off.
    #[serde(default)]
    pub c_1: f64,
    #[serde(default)]
    pub c_2: f64,
    /// Distance (in `length_unit_m`) at which the arctan term is half-way.
    #[serde(default)]
    pub c_3: f64,
    /// Multiplies every reward, goal included: the authors divide the intruder reward by 100.
    pub scale: f64,
}

/// Episode cap. It is a truncation applied outside the dynamics (Gymnasium's TimeLimit).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Episode {
    pub max_steps: u32,
}

/// Test protocol (paper §4.1: 160 boundary starts; §4.2: 500 episodes).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Evaluation {
    pub protocol: Protocol,
    /// Seed of the evaluation episodes (intruder draws, position noise, sampled actions).
    pub seed: u64,
    /// Use the policy's mean action or a seeded sample from it.
    pub actions: ActionMode,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
pub enum Protocol {
    /// One episode from every point of the map boundary, `spacing_m` apart along it.
    BoundaryStarts { spacing_m: f64 },
    /// `episodes` episodes with seeds `seed`, `seed + 1`, ….
    SeededEpisodes { episodes: u32 },
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ActionMode {
    Mean,
    Sampled,
}

/// Where an experiment came from, for error messages.
#[derive(Debug, Clone)]
pub struct Source {
    /// File path, or `built-in <name>`.
    pub origin: String,
    pub text: String,
}

/// Finds an experiment by name or path: a path to a `.toml` file; else `<dir>/<name>.toml`;
/// else a built-in case.
pub fn locate(name_or_path: &str, dir: &Path) -> Result<Source> {
    let as_path = Path::new(name_or_path);
    if name_or_path.ends_with(".toml") || as_path.components().count() > 1 {
        return read_source(as_path);
    }
    let in_dir = dir.join(format!("{name_or_path}.toml"));
    if in_dir.is_file() {
        return read_source(&in_dir);
    }
    if let Some((_, text)) = BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
        return Ok(Source {
            origin: format!("built-in experiment `{name_or_path}`"),
            text: (*text).to_string(),
        });
    }
    Err(Error::UnknownExperiment {
        name: name_or_path.to_string(),
        valid: available(dir).join(", "),
    })
}

fn read_source(path: &Path) -> Result<Source> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    Ok(Source {
        origin: path.display().to_string(),
        text,
    })
}

/// Names of all experiments: the `.toml` files of `dir` and the built-in cases.
pub fn available(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = BUILTIN.iter().map(|(n, _)| n.to_string()).collect();
    if let Ok(entries) = std::fs::read_dir(dir) {
        for entry in entries.flatten() {
            let p = entry.path();
            if p.extension().is_some_and(|e| e == "toml")
                && let Some(stem) = p.file_stem().and_then(|s| s.to_str())
            {
                names.push(stem.to_string());
            }
        }
    }
    names.sort();
    names.dedup();
    names
}

/// Loads an experiment, applies `--set` overrides in order, and validates the result.
pub fn load(name_or_path: &str, dir: &Path, overrides: &[String]) -> Result<Experiment> {
    let source = locate(name_or_path, dir)?;
    from_source(&source, overrides)
}

/// Parses, overrides and validates an experiment from its text.
pub fn from_source(source: &Source, overrides: &[String]) -> Result<Experiment> {
    // Parsing the text directly keeps line numbers and key paths in the file's errors.
    let parse_err = |e: toml::de::Error| Error::Parse {
        origin: source.origin.clone(),
        message: e.to_string().trim().to_string(),
    };
    let exp: Experiment = toml::from_str(&source.text).map_err(parse_err)?;
    exp.validate(&source.origin)?;
    if overrides.is_empty() {
        return Ok(exp);
    }
    let mut table: toml::Table = toml::from_str(&source.text).map_err(parse_err)?;
    for spec in overrides {
        apply_override(&mut table, spec)?;
        deserialize(&table).map_err(|message| Error::Override {
            spec: spec.clone(),
            message,
        })?;
    }
    let exp = deserialize(&table).expect("checked above");
    let origin = format!("{} with --set {}", source.origin, overrides.join(" --set "));
    exp.validate(&origin)?;
    Ok(exp)
}

fn deserialize(table: &toml::Table) -> std::result::Result<Experiment, String> {
    Experiment::deserialize(toml::Value::Table(table.clone())).map_err(|e| {
        let msg = e.to_string();
        msg.trim().to_string()
    })
}

/// Applies `a.b.c=value` to a TOML table. The value is parsed as a TOML value (`0.01`,
/// `true`, `[1, 2]`, `"text"`); a bare word that is not valid TOML is taken as a string.
/// Arrays of tables are addressed by index: `obstacles.0.radius_m=300`.
pub fn apply_override(table: &mut toml::Table, spec: &str) -> Result<()> {
    let err = |message: String| Error::Override {
        spec: spec.to_string(),
        message,
    };
    let (key, raw) = spec
        .split_once('=')
        .ok_or_else(|| err("expected KEY=VALUE, e.g. reward.c_g=0.01".into()))?;
    let key = key.trim();
    let raw = raw.trim();
    if key.is_empty() || key.split('.').any(str::is_empty) {
        return Err(err("empty key segment".into()));
    }
    if raw.is_empty() {
        return Err(err("empty value".into()));
    }
    let value = parse_value(raw);
    let parts: Vec<&str> = key.split('.').collect();
    let mut root = toml::Value::Table(std::mem::take(table));
    let result = set_path(&mut root, &parts, value).map_err(err);
    if let toml::Value::Table(t) = root {
        *table = t;
    }
    result
}

fn set_path(
    root: &mut toml::Value,
    parts: &[&str],
    value: toml::Value,
) -> std::result::Result<(), String> {
    let mut node = root;
    for (i, part) in parts.iter().enumerate() {
        let last = i + 1 == parts.len();
        let path = parts[..=i].join(".");
        node = match node {
            toml::Value::Table(t) => {
                if last {
                    t.insert(part.to_string(), value);
                    return Ok(());
                }
                // A missing intermediate table is created; serde then rejects unknown keys.
                t.entry(part.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            }
            toml::Value::Array(a) => {
                let idx: usize = part
                    .parse()
                    .map_err(|_| format!("`{path}`: `{part}` is not an array index"))?;
                let len = a.len();
                let slot = a.get_mut(idx).ok_or_else(|| {
                    format!("`{path}`: index {idx} out of range (array has {len} entries)")
                })?;
                if last {
                    *slot = value;
                    return Ok(());
                }
                slot
            }
            _ => {
                return Err(format!(
                    "`{}` is a value, not a table",
                    parts[..i].join(".")
                ));
            }
        };
    }
    unreachable!("the loop returns on the last segment")
}

fn parse_value(raw: &str) -> toml::Value {
    let doc = format!("v = {raw}");
    match toml::from_str::<toml::Table>(&doc) {
        Ok(mut t) => t.remove("v").expect("key v"),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

// ---------------------------------------------------------------------------------------------
// Validation
// ---------------------------------------------------------------------------------------------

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
        if self.episode.max_steps == 0 {
            return Err(c.fail("episode.max_steps", "must be >= 1"));
        }
        match self.evaluation.protocol {
            Protocol::BoundaryStarts { spacing_m } => {
                c.positive("evaluation.protocol.spacing_m", spacing_m)?;
                let perimeter =
                    2.0 * (self.map.x_m[1] - self.map.x_m[0] + self.map.y_m[1] - self.map.y_m[0]);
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
        Ok(())
    }

    /// Number of action components: heading, plus speed when speed control is on.
    pub fn action_dim(&self) -> usize {
        if self.dynamics.speed_control { 2 } else { 1 }
    }

    /// Length of the observation vector (paper eqs. 5–8).
    pub fn observation_dim(&self) -> usize {
        let s0 = if self.observation.goal_vector { 5 } else { 3 };
        s0 + 2 * self.obstacles.len() + 7 * self.intruders.len()
    }

    /// The resolved configuration as TOML text (written first into every run directory).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("experiment serialises")
    }
}

/// Lists `(name, summary)` for every available experiment; broken files are listed with
/// their error instead of a summary.
pub fn list(dir: &Path) -> Vec<(String, std::result::Result<String, String>)> {
    available(dir)
        .into_iter()
        .map(|name| {
            let summary = load(&name, dir, &[])
                .map(|e| e.summary)
                .map_err(|e| e.to_string());
            (name, summary)
        })
        .collect()
}
