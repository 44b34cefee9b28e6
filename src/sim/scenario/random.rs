//! Randomised scenarios: a field that takes a distribution instead of a value, drawn afresh
//! for every training episode (domain randomisation). In a file the distribution stands
//! where the value would:
//!
//! ```toml
//! [[intruders]]
//! speed_mps = { uniform = [15.0, 35.0], from = 20.0 }   # any speed in [15, 35] m/s
//! heading_deg = { from = [-90.0, 0.0], to = [-135.0, 45.0] }   # a range widened
//! [spawn]
//! intruder_count = { choice = [2, 3, 4, 5], from = 3 }
//! ```
//!
//! `from` is the nominal value — the paper case's: the scenario's typed fields hold it, the
//! validation and test protocols fly it (unless `evaluation.randomized`), and a
//! [`Curriculum`] widens the distribution out of it over training. Absent, it is the
//! middle of a uniform range and the first entry of a choice.
//!
//! [`RANDOMISABLE`] lists the fields that take one; [`extract`] takes the distributions out
//! of a file's table (the typed parse then reads the nominal values) and [`inline`] puts
//! them back (the resolved file a run directory keeps). The environment draws them at each
//! reset ([`Randomized::draw`], [`apply`]), from the episode's own generator, so a
//! randomised episode is as seeded as any other; a scenario without distributions draws
//! nothing extra.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::fields::Violation;
use crate::sim::scenario::{Obstacle, Scenario, Uncertainty};

/// What kind of value a randomisable field holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A real number: `uniform` or `choice`.
    Real,
    /// A whole number (a count): `choice` only.
    Count,
    /// A `[lo, hi]` range drawn from per episode: widened `from` → `to`.
    Range,
}

/// The fields that take a distribution (paths as in the field table: `[]` is any entry of an
/// array of tables, a trailing `[]` either component of a point), with their kind.
pub const RANDOMISABLE: &[(&str, Kind, &str)] = &[
    ("intruders[].speed_mps", Kind::Real, "an intruder's speed"),
    (
        "intruders[].heading_deg",
        Kind::Range,
        "an intruder's heading range",
    ),
    (
        "intruders[].x_m",
        Kind::Range,
        "an intruder's origin box, x",
    ),
    (
        "intruders[].y_m",
        Kind::Range,
        "an intruder's origin box, y",
    ),
    (
        "spawn.intruder_count",
        Kind::Count,
        "intruders per episode (more than listed: the list repeats)",
    ),
    ("obstacles[].radius_m", Kind::Real, "a circle's radius"),
    (
        "obstacles[].center_m[]",
        Kind::Real,
        "a circle's centre, x or y",
    ),
    (
        "spawn.obstacle_count",
        Kind::Count,
        "obstacles per episode (the first n listed)",
    ),
    ("goal.position_m[]", Kind::Real, "the goal, x or y"),
    ("start.x_m", Kind::Range, "the start box, x"),
    ("start.y_m", Kind::Range, "the start box, y"),
    (
        "uncertainty.probability",
        Kind::Real,
        "the chance of a position jump per step",
    ),
    (
        "uncertainty.radius_m",
        Kind::Real,
        "the size of a position jump",
    ),
    ("dynamics.wind_mps[]", Kind::Real, "the wind, east or north"),
];

/// A distribution of one field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Dist {
    /// Uniform in `[lo, hi]`.
    Uniform {
        /// Lower end.
        lo: f64,
        /// Upper end.
        hi: f64,
        /// The nominal value (in `[lo, hi]`).
        from: f64,
    },
    /// One of `values`, each equally likely.
    Choice {
        /// The values.
        values: Vec<f64>,
        /// The nominal value (one of them).
        from: f64,
    },
    /// A range field widened: `from` (nominal) to `to` (containing it).
    Widen {
        /// The nominal range.
        from: [f64; 2],
        /// The widest range.
        to: [f64; 2],
    },
}

/// One randomised field of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Randomized {
    /// Its concrete path (`intruders[1].speed_mps`, `goal.position_m[0]`).
    pub field: String,
    /// Its distribution.
    pub dist: Dist,
}

/// A drawn value: a number or a range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drawn {
    /// For [`Kind::Real`] and [`Kind::Count`] fields.
    Value(f64),
    /// For [`Kind::Range`] fields.
    Range([f64; 2]),
}

/// A schedule that widens every distribution out of its nominal value over training:
/// width 0 is the nominal scenario, 1 the distributions as written.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Curriculum {
    /// Fraction of the training steps at which widening begins (the width is `initial`
    /// until then).
    pub start: f64,
    /// Fraction of the training steps by which the distributions are fully wide.
    pub end: f64,
    /// Width before `start` (0: the nominal scenario).
    #[serde(default)]
    pub initial: f64,
}

impl Curriculum {
    /// The width at training progress `p` (steps done over the budget): `initial` until
    /// `start`, linear to 1 at `end`, 1 after.
    pub fn width_at(&self, p: f64) -> f64 {
        let t = ((p - self.start) / (self.end - self.start)).clamp(0.0, 1.0);
        self.initial + (1.0 - self.initial) * t
    }

    /// `start < end`, both and `initial` within [0, 1].
    pub fn check(&self) -> Result<(), Violation> {
        let bad = |field: &str, message: String| Violation {
            field: format!("curriculum.{field}"),
            message,
        };
        for (name, v) in [
            ("start", self.start),
            ("end", self.end),
            ("initial", self.initial),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(bad(name, format!("must be within [0, 1], got {v}")));
            }
        }
        if self.end <= self.start {
            return Err(bad(
                "end",
                format!(
                    "the curriculum ends ({}) before it starts ({}): need start < end",
                    self.end, self.start
                ),
            ));
        }
        Ok(())
    }
}

impl Dist {
    /// The nominal value the typed field holds.
    fn nominal(&self) -> toml::Value {
        match self {
            Dist::Uniform { from, .. } | Dist::Choice { from, .. } => toml::Value::Float(*from),
            Dist::Widen { from, .. } => range_value(*from),
        }
    }

    /// The values at the edges of its support (each is validated as the field's value).
    pub fn extremes(&self) -> Vec<Drawn> {
        match self {
            Dist::Uniform { lo, hi, .. } => vec![Drawn::Value(*lo), Drawn::Value(*hi)],
            Dist::Choice { values, .. } => values.iter().map(|&v| Drawn::Value(v)).collect(),
            Dist::Widen { to, .. } => vec![Drawn::Range(*to)],
        }
    }

    /// The file form (`{ uniform = [lo, hi], from = x }` …).
    fn to_value(&self, kind: Kind) -> toml::Value {
        let mut t = toml::Table::new();
        let num = |v: f64| {
            if kind == Kind::Count {
                toml::Value::Integer(v as i64)
            } else {
                toml::Value::Float(v)
            }
        };
        match self {
            Dist::Uniform { lo, hi, from } => {
                t.insert(
                    "uniform".into(),
                    toml::Value::Array(vec![num(*lo), num(*hi)]),
                );
                t.insert("from".into(), num(*from));
            }
            Dist::Choice { values, from } => {
                t.insert(
                    "choice".into(),
                    toml::Value::Array(values.iter().map(|&v| num(v)).collect()),
                );
                t.insert("from".into(), num(*from));
            }
            Dist::Widen { from, to } => {
                t.insert("from".into(), range_value(*from));
                t.insert("to".into(), range_value(*to));
            }
        }
        toml::Value::Table(t)
    }
}

fn range_value(r: [f64; 2]) -> toml::Value {
    toml::Value::Array(vec![toml::Value::Float(r[0]), toml::Value::Float(r[1])])
}

impl Randomized {
    /// Draws the field's value for one episode at curriculum width `w` (1: as written):
    /// uniform in `[from − w·(from − lo), from + w·(hi − from)]`; a choice is `from` with
    /// probability 1 − w, else uniform among the values; a widened range is
    /// `from + w·(to − from)` at each end (the episode then draws within it as the field
    /// always does). One draw from `rng` for a uniform, two for a choice, whatever `w`.
    pub fn draw(&self, rng: &mut impl Rng, w: f64) -> Drawn {
        match &self.dist {
            Dist::Uniform { lo, hi, from } => {
                let (a, b) = (from - w * (from - lo), from + w * (hi - from));
                Drawn::Value(a + (b - a) * rng.random::<f64>())
            }
            Dist::Choice { values, from } => {
                let u = rng.random::<f64>();
                let k = rng.random_range(0..values.len());
                Drawn::Value(if u < w { values[k] } else { *from })
            }
            Dist::Widen { from, to } => Drawn::Range([
                from[0] + w * (to[0] - from[0]),
                from[1] + w * (to[1] - from[1]),
            ]),
        }
    }
}

/// The randomisable pattern of a concrete path (`intruders[2].speed_mps` →
/// `intruders[].speed_mps`), and its kind.
fn pattern_of(field: &str) -> Option<(&'static str, Kind)> {
    let mut pattern = String::new();
    let mut chars = field.chars().peekable();
    while let Some(c) = chars.next() {
        pattern.push(c);
        if c == '[' {
            while chars.peek().is_some_and(|d| d.is_ascii_digit()) {
                chars.next();
            }
        }
    }
    RANDOMISABLE
        .iter()
        .find(|(p, _, _)| *p == pattern)
        .map(|(p, k, _)| (*p, *k))
}

/// Whether a TOML value looks like a distribution: a table whose keys are distribution
/// words (or any table standing where a number is expected).
fn is_dist_table(t: &toml::Table) -> bool {
    t.keys()
        .any(|k| matches!(k.as_str(), "uniform" | "choice" | "from" | "to"))
}

fn real(v: &toml::Value, field: &str, what: &str) -> Result<f64, Violation> {
    match v {
        toml::Value::Float(f) => Ok(*f),
        toml::Value::Integer(i) => Ok(*i as f64),
        other => Err(Violation {
            field: field.into(),
            message: format!("{what}: expected a number, got {other}"),
        }),
    }
}

fn pair(v: &toml::Value, field: &str, what: &str) -> Result<[f64; 2], Violation> {
    let items = v.as_array().ok_or_else(|| Violation {
        field: field.into(),
        message: format!("{what}: expected [lo, hi]"),
    })?;
    let xs: Vec<f64> = items
        .iter()
        .map(|x| real(x, field, what))
        .collect::<Result<_, _>>()?;
    <[f64; 2]>::try_from(xs.as_slice()).map_err(|_| Violation {
        field: field.into(),
        message: format!("{what}: expected exactly 2 numbers, got {}", xs.len()),
    })
}

/// Reads the distribution at `field` (of `kind`) from its table.
fn parse_dist(t: &toml::Table, field: &str, kind: Kind) -> Result<Dist, Violation> {
    let bad = |message: String| Violation {
        field: field.into(),
        message,
    };
    let allowed: &[&str] = match kind {
        Kind::Real => &["uniform", "choice", "from"],
        Kind::Count => &["choice", "from"],
        Kind::Range => &["from", "to"],
    };
    if let Some(k) = t.keys().find(|k| !allowed.contains(&k.as_str())) {
        let expected = match kind {
            Kind::Real => {
                "`{ uniform = [lo, hi] }` or `{ choice = [a, b, …] }`, with an optional `from`"
            }
            Kind::Count => "`{ choice = [n, m, …] }` of whole numbers, with an optional `from`",
            Kind::Range => "`{ from = [lo, hi], to = [lo, hi] }` (a range widened)",
        };
        return Err(bad(format!(
            "unknown distribution `{k}`: expected {expected}"
        )));
    }
    let check_whole = |v: f64| {
        if kind == Kind::Count && (v.fract() != 0.0 || v < 0.0) {
            Err(bad(format!("a count must be a whole number ≥ 0, got {v}")))
        } else {
            Ok(())
        }
    };
    let from = t.get("from");
    match kind {
        Kind::Range => {
            let (Some(f), Some(to)) = (from, t.get("to")) else {
                return Err(bad("a widened range needs both `from` and `to`".into()));
            };
            let (from, to) = (pair(f, field, "from")?, pair(to, field, "to")?);
            for (name, r) in [("from", from), ("to", to)] {
                if r[0] > r[1] {
                    return Err(bad(format!(
                        "{name}: inverted range [{}, {}]: need lo ≤ hi",
                        r[0], r[1]
                    )));
                }
            }
            if to[0] > from[0] || to[1] < from[1] {
                return Err(bad(format!(
                    "to = [{}, {}] does not contain from = [{}, {}]: a range is widened",
                    to[0], to[1], from[0], from[1]
                )));
            }
            Ok(Dist::Widen { from, to })
        }
        Kind::Real | Kind::Count => {
            if let Some(u) = t.get("uniform") {
                if t.contains_key("choice") {
                    return Err(bad("either `uniform` or `choice`, not both".into()));
                }
                let [lo, hi] = pair(u, field, "uniform")?;
                if lo.is_nan() || hi.is_nan() || lo >= hi {
                    return Err(bad(format!(
                        "uniform: empty or inverted range [{lo}, {hi}]: need lo < hi"
                    )));
                }
                let from = match from {
                    Some(f) => real(f, field, "from")?,
                    None => 0.5 * (lo + hi),
                };
                if !(lo..=hi).contains(&from) {
                    return Err(bad(format!("from = {from} lies outside [{lo}, {hi}]")));
                }
                Ok(Dist::Uniform { lo, hi, from })
            } else if let Some(c) = t.get("choice") {
                let items = c
                    .as_array()
                    .ok_or_else(|| bad("choice: expected a list of values".into()))?;
                let values: Vec<f64> = items
                    .iter()
                    .map(|x| real(x, field, "choice"))
                    .collect::<Result<_, _>>()?;
                if values.is_empty() {
                    return Err(bad("choice: an empty list".into()));
                }
                for &v in &values {
                    check_whole(v)?;
                }
                let from = match from {
                    Some(f) => real(f, field, "from")?,
                    None => values[0],
                };
                if !values.contains(&from) {
                    return Err(bad(format!("from = {from} is not one of the choices")));
                }
                Ok(Dist::Choice { values, from })
            } else {
                Err(bad(match kind {
                    Kind::Count => "a count takes `{ choice = [n, m, …] }`".into(),
                    _ => "a distribution needs `uniform` or `choice`".into(),
                }))
            }
        }
    }
}

/// Takes every distribution out of a file's (or a resolved configuration's) table, leaving
/// the nominal value in its place; the distributions in file order. A distribution where
/// no field takes one, or a malformed one, is an error naming the field.
pub fn extract(root: &mut toml::Table) -> Result<Vec<Randomized>, Violation> {
    let mut out = Vec::new();
    for (key, value) in root.iter_mut() {
        walk(value, key.clone(), &mut out)?;
    }
    Ok(out)
}

fn walk(v: &mut toml::Value, at: String, out: &mut Vec<Randomized>) -> Result<(), Violation> {
    match v {
        // A distribution word, or any table where a randomisable field's value stands.
        toml::Value::Table(t) if is_dist_table(t) || pattern_of(&at).is_some() => {
            let Some((_, kind)) = pattern_of(&at) else {
                let fields: Vec<&str> = RANDOMISABLE.iter().map(|(p, _, _)| *p).collect();
                return Err(Violation {
                    field: at,
                    message: format!(
                        "takes no distribution; the fields that do: {}",
                        fields.join(", ")
                    ),
                });
            };
            let dist = parse_dist(t, &at, kind)?;
            *v = dist.nominal();
            if let (Kind::Count, toml::Value::Float(f)) = (kind, &*v) {
                *v = toml::Value::Integer(*f as i64);
            }
            out.push(Randomized { field: at, dist });
            Ok(())
        }
        toml::Value::Table(t) => {
            for (k, child) in t.iter_mut() {
                walk(child, format!("{at}.{k}"), out)?;
            }
            Ok(())
        }
        toml::Value::Array(items) => {
            for (i, child) in items.iter_mut().enumerate() {
                walk(child, format!("{at}[{i}]"), out)?;
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

/// Puts the distributions back into a scenario's TOML form (the inverse of [`extract`]).
pub fn inline(root: &mut toml::Value, randomized: &[Randomized]) {
    for r in randomized {
        let kind = pattern_of(&r.field).map_or(Kind::Real, |(_, k)| k);
        if let Some(slot) = slot_mut(root, &r.field) {
            *slot = r.dist.to_value(kind);
        }
    }
}

/// The value at a concrete path (`a.b[2].c[0]`).
fn slot_mut<'a>(root: &'a mut toml::Value, field: &str) -> Option<&'a mut toml::Value> {
    let mut node = root;
    for part in field.split('.') {
        let (key, indices) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        node = node.as_table_mut()?.get_mut(key)?;
        for idx in indices.split('[').filter(|s| !s.is_empty()) {
            let i: usize = idx.trim_end_matches(']').parse().ok()?;
            node = node.as_array_mut()?.get_mut(i)?;
        }
    }
    Some(node)
}

/// The segments of a concrete path: `intruders[2].speed_mps` → `[("intruders", [2]),
/// ("speed_mps", [])]`.
fn segments(field: &str) -> Vec<(&str, Vec<usize>)> {
    field
        .split('.')
        .map(|part| match part.find('[') {
            Some(i) => (
                &part[..i],
                part[i..]
                    .split('[')
                    .filter(|s| !s.is_empty())
                    .filter_map(|s| s.trim_end_matches(']').parse().ok())
                    .collect(),
            ),
            None => (part, Vec::new()),
        })
        .collect()
}

/// Sets `field` of `s` to `value` (a field of [`RANDOMISABLE`], as [`extract`] found it).
pub fn apply(s: &mut Scenario, field: &str, value: Drawn) -> Result<(), String> {
    let seg = segments(field);
    let names: Vec<&str> = seg.iter().map(|(n, _)| *n).collect();
    let index = |k: usize| seg.get(k).and_then(|(_, i)| i.first().copied());
    let component = |k: usize| {
        seg.get(k)
            .and_then(|(_, i)| i.first().copied())
            .unwrap_or(0)
    };
    let missing = || format!("`{field}`: no such entry");
    let (v, r) = match value {
        Drawn::Value(v) => (v, [v, v]),
        Drawn::Range(r) => (f64::NAN, r),
    };
    match names.as_slice() {
        ["intruders", f] => {
            let i = s
                .intruders
                .get_mut(index(0).ok_or_else(missing)?)
                .ok_or_else(missing)?;
            match *f {
                "speed_mps" => i.speed_mps = v,
                "heading_deg" => i.heading_deg = r,
                "x_m" => i.x_m = r,
                "y_m" => i.y_m = r,
                _ => return Err(missing()),
            }
        }
        ["obstacles", f] => {
            let o = s
                .obstacles
                .get_mut(index(0).ok_or_else(missing)?)
                .ok_or_else(missing)?;
            match (o, *f) {
                (Obstacle::Circle { radius_m, .. }, "radius_m") => *radius_m = v,
                (Obstacle::Circle { center_m, .. }, "center_m") => center_m[component(1)] = v,
                _ => return Err(format!("`{field}`: not a circle's field")),
            }
        }
        ["spawn", "intruder_count"] => s.spawn.intruder_count = Some(v as u32),
        ["spawn", "obstacle_count"] => s.spawn.obstacle_count = Some(v as u32),
        ["goal", "position_m"] => s.goal.position_m[component(1)] = v,
        ["start", axis] => match (&mut s.start, *axis) {
            (crate::sim::scenario::Start::Box { x_m, .. }, "x_m") => *x_m = r,
            (crate::sim::scenario::Start::Box { y_m, .. }, "y_m") => *y_m = r,
            _ => return Err(format!("`{field}`: the start is not a box")),
        },
        ["uncertainty", f] => match (&mut s.uncertainty, *f) {
            (Uncertainty::PositionRing { probability, .. }, "probability") => *probability = v,
            (Uncertainty::PositionRing { radius_m, .. }, "radius_m") => *radius_m = v,
            _ => return Err(format!("`{field}`: no position uncertainty to vary")),
        },
        ["dynamics", "wind_mps"] => s.dynamics.wind_mps[component(1)] = v,
        _ => return Err(missing()),
    }
    Ok(())
}

/// The scenario one episode flies, and the values drawn: `base` with every distribution
/// drawn at width `w`, the counts applied (intruders beyond the listed ones repeat the list;
/// obstacles are the first `n`), and the observation's slots kept at the base's layout.
pub fn episode(base: &Scenario, rng: &mut impl Rng, w: f64) -> (Scenario, Vec<Drawn>) {
    let draws: Vec<Drawn> = base.randomize.iter().map(|r| r.draw(rng, w)).collect();
    (with_draws(base, &draws), draws)
}

fn with_draws(base: &Scenario, draws: &[Drawn]) -> Scenario {
    let mut s = base.clone();
    for (r, d) in base.randomize.iter().zip(draws) {
        apply(&mut s, &r.field, *d).expect("validated when the scenario was read");
    }
    s.nominal_episode_of(base)
}

/// [`episode`] from drawn values given flat (a range two numbers), as a checkpoint keeps
/// them; an error when they do not fit `base`'s distributions.
pub fn episode_from(base: &Scenario, flat: &[f64]) -> Result<(Scenario, Vec<Drawn>), String> {
    let mut draws = Vec::new();
    let mut k = 0;
    for r in &base.randomize {
        let d = match r.dist {
            Dist::Widen { .. } => flat.get(k..k + 2).map(|x| Drawn::Range([x[0], x[1]])),
            _ => flat.get(k).map(|&x| Drawn::Value(x)),
        };
        k += if matches!(r.dist, Dist::Widen { .. }) {
            2
        } else {
            1
        };
        draws.push(d.ok_or("the environment state's drawn values do not fit the scenario")?);
    }
    if k != flat.len() {
        return Err("the environment state's drawn values do not fit the scenario".into());
    }
    Ok((with_draws(base, &draws), draws))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn table(text: &str) -> toml::Table {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn draws_are_seeded_and_stay_in_their_support() {
        let dists = [
            Dist::Uniform {
                lo: 15.0,
                hi: 35.0,
                from: 20.0,
            },
            Dist::Choice {
                values: vec![2.0, 3.0, 5.0],
                from: 3.0,
            },
            Dist::Widen {
                from: [-90.0, 0.0],
                to: [-135.0, 45.0],
            },
        ];
        for dist in dists {
            let r = Randomized {
                field: "x".into(),
                dist: dist.clone(),
            };
            let run = |seed: u64, w: f64| {
                let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
                (0..2000).map(|_| r.draw(&mut rng, w)).collect::<Vec<_>>()
            };
            assert!(run(7, 1.0) == run(7, 1.0), "seeded");
            if !matches!(dist, Dist::Widen { .. }) {
                assert!(run(7, 1.0) != run(8, 1.0), "the seed matters");
            }
            for w in [0.0, 0.3, 1.0] {
                let xs = run(1, w);
                match &dist {
                    Dist::Uniform { lo, hi, from } => {
                        let (a, b) = (from - w * (from - lo), from + w * (hi - from));
                        assert!(
                            xs.iter()
                                .all(|d| matches!(d, Drawn::Value(v) if (a..=b).contains(v)))
                        );
                        if w == 1.0 {
                            // Both ends of the support are reached (to within 1 %).
                            let vs: Vec<f64> = xs
                                .iter()
                                .map(|d| match d {
                                    Drawn::Value(v) => *v,
                                    _ => f64::NAN,
                                })
                                .collect();
                            assert!(vs.iter().cloned().fold(f64::INFINITY, f64::min) < 15.2);
                            assert!(vs.iter().cloned().fold(f64::NEG_INFINITY, f64::max) > 34.8);
                        }
                    }
                    Dist::Choice { values, from } => {
                        assert!(
                            xs.iter()
                                .all(|d| matches!(d, Drawn::Value(v) if values.contains(v)))
                        );
                        let nominal = xs.iter().filter(|d| **d == Drawn::Value(*from)).count();
                        if w == 0.0 {
                            assert_eq!(nominal, xs.len());
                        }
                        if w == 1.0 {
                            // About a third each.
                            assert!((550..800).contains(&nominal), "{nominal}");
                        }
                    }
                    Dist::Widen { .. } => {
                        let want = [-90.0 - w * 45.0, 0.0 + w * 45.0];
                        assert!(xs.iter().all(|d| *d == Drawn::Range(want)));
                    }
                }
            }
        }
    }

    #[test]
    fn extraction_leaves_the_nominal_value_and_inlining_restores_the_file() {
        let mut t = table(
            r#"
            [goal]
            position_m = [{ uniform = [800.0, 1200.0] }, 2000.0]
            [spawn]
            intruder_count = { choice = [2, 3, 4], from = 3 }
            [[intruders]]
            speed_mps = { uniform = [15.0, 35.0], from = 20.0 }
            heading_deg = { from = [-90.0, 0.0], to = [-135.0, 45.0] }
            "#,
        );
        let r = extract(&mut t).unwrap();
        let fields: Vec<&str> = r.iter().map(|r| r.field.as_str()).collect();
        assert_eq!(
            fields,
            [
                "goal.position_m[0]",
                "intruders[0].heading_deg",
                "intruders[0].speed_mps",
                "spawn.intruder_count"
            ]
        );
        assert_eq!(t["goal"]["position_m"][0].as_float(), Some(1000.0));
        assert_eq!(t["spawn"]["intruder_count"].as_integer(), Some(3));
        assert_eq!(t["intruders"][0]["speed_mps"].as_float(), Some(20.0));
        assert_eq!(
            t["intruders"][0]["heading_deg"],
            toml::Value::Array(vec![(-90.0).into(), 0.0.into()])
        );
        let mut v = toml::Value::Table(t);
        inline(&mut v, &r);
        let mut again = v.as_table().unwrap().clone();
        assert_eq!(extract(&mut again).unwrap(), r, "a round trip");
    }

    #[test]
    fn bad_distributions_are_errors_naming_the_field() {
        let err = |text: &str| extract(&mut table(text)).unwrap_err();
        let e = err("[[intruders]]\nspeed_mps = { uniform = [30.0, 20.0] }");
        assert_eq!(e.field, "intruders[0].speed_mps");
        assert!(e.message.contains("empty or inverted"), "{e}");
        let e = err("[[intruders]]\nspeed_mps = { uniform = [20.0, 20.0] }");
        assert!(e.message.contains("empty or inverted"), "{e}");
        let e = err("[[intruders]]\nspeed_mps = { gaussian = [20.0, 2.0] }");
        assert!(e.message.contains("unknown distribution `gaussian`"), "{e}");
        let e = err("[dynamics]\ndt_s = { uniform = [0.5, 1.0] }");
        assert_eq!(e.field, "dynamics.dt_s");
        assert!(e.message.contains("takes no distribution"), "{e}");
        let e = err("[spawn]\nintruder_count = { uniform = [2, 5] }");
        assert!(e.message.contains("unknown distribution `uniform`"), "{e}");
        let e = err("[spawn]\nintruder_count = { choice = [2, 2.5] }");
        assert!(e.message.contains("whole number"), "{e}");
        let e = err("[[intruders]]\nheading_deg = { from = [0.0, 90.0], to = [10.0, 80.0] }");
        assert!(e.message.contains("does not contain"), "{e}");
        let e = err("[[intruders]]\nheading_deg = { from = [0.0, 90.0], to = [180.0, 100.0] }");
        assert!(e.message.contains("inverted"), "{e}");
        let e = err("[[intruders]]\nspeed_mps = { choice = [] }");
        assert!(e.message.contains("empty list"), "{e}");
        let e = err("[[intruders]]\nspeed_mps = { uniform = [10.0, 30.0], from = 40.0 }");
        assert!(e.message.contains("outside"), "{e}");
    }

    #[test]
    fn a_curriculum_widens_linearly_and_must_end_after_it_starts() {
        let c = Curriculum {
            start: 0.2,
            end: 0.6,
            initial: 0.0,
        };
        assert_eq!(c.width_at(0.0), 0.0);
        assert_eq!(c.width_at(0.2), 0.0);
        assert!((c.width_at(0.4) - 0.5).abs() < 1e-12);
        assert_eq!(c.width_at(0.9), 1.0);
        let e = Curriculum {
            start: 0.5,
            end: 0.3,
            initial: 0.0,
        }
        .check()
        .unwrap_err();
        assert_eq!(e.field, "curriculum.end");
        assert!(e.message.contains("before it starts"), "{e}");
    }
}
