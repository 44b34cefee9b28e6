//! Robustness suites: shifts of an experiment, each a field changed at several magnitudes,
//! every policy flown on each shifted case's test protocol (the same episodes for every
//! policy: paired), marked inside or outside a training distribution.
//!
//! A suite file (`experiments/suites/<case>.toml`):
//!
//! ```toml
//! experiment = "moving_stochastic"
//! [[shift]]
//! name = "intruder speed"
//! field = "intruders.speed_mps"   # an array without an index: every entry
//! apply = "set"                   # set | scale | widen
//! magnitudes = [25.0, 30.0, 35.0]
//! inside = [true, false, false]   # each magnitude inside a training distribution? (default: no)
//! ```
//!
//! `set` puts the magnitude into a number field; `scale` multiplies a number or both ends
//! of a range by it (> 0); `widen` moves a range's ends apart by it on each side (≥ 0, in
//! the field's unit). Every shifted case is validated like an experiment file before
//! anything flies: a shift that leaves a field's limits is an error naming the shift and
//! the field.

use std::path::Path;

use serde::Deserialize;

use crate::error::{Error, Result};
use crate::experiment::Experiment;

/// How a shift changes its field.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Apply {
    /// The field becomes the magnitude.
    Set,
    /// The field (or both ends of a range) is multiplied by the magnitude.
    Scale,
    /// A range's ends move apart by the magnitude on each side.
    Widen,
}

/// One shift as a suite file writes it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShiftSpec {
    /// What the table and the figure call it.
    pub name: String,
    /// Dotted path of the field (`intruders.speed_mps`, `obstacles.0.radius_m`).
    pub field: String,
    /// How the magnitude applies.
    pub apply: Apply,
    /// The magnitudes, in the figure's order.
    pub magnitudes: Vec<f64>,
    /// Whether each magnitude lies inside a training distribution (absent: none does).
    #[serde(default)]
    pub inside: Vec<bool>,
}

/// A suite file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteFile {
    /// The experiment the shifts apply to.
    pub experiment: String,
    /// The shifts.
    #[serde(rename = "shift")]
    pub shifts: Vec<ShiftSpec>,
}

/// One shifted case: the shift, its magnitude, and the `--set` overrides that make it.
#[derive(Debug, Clone, PartialEq)]
pub struct ShiftedCase {
    /// The shift's name.
    pub shift: String,
    /// The field.
    pub field: String,
    /// How.
    pub apply: Apply,
    /// The magnitude.
    pub magnitude: f64,
    /// Inside a training distribution.
    pub inside: bool,
    /// The overrides, in `key=value` form.
    pub overrides: Vec<String>,
}

/// Reads a suite file.
pub fn read(path: &Path) -> Result<SuiteFile> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    toml::from_str(&text).map_err(|e| Error::Parse {
        origin: path.display().to_string(),
        message: e.to_string().trim().to_string(),
    })
}

/// The leaf paths `field` names in `table` (every entry of an array addressed without an
/// index), with their values.
fn leaves(
    table: &toml::Value,
    field: &str,
) -> std::result::Result<Vec<(String, toml::Value)>, String> {
    fn walk(
        v: &toml::Value,
        parts: &[&str],
        at: String,
        out: &mut Vec<(String, toml::Value)>,
    ) -> std::result::Result<(), String> {
        let Some((first, rest)) = parts.split_first() else {
            out.push((at, v.clone()));
            return Ok(());
        };
        let join = |k: &str| {
            if at.is_empty() {
                k.to_string()
            } else {
                format!("{at}.{k}")
            }
        };
        match v {
            toml::Value::Table(t) => {
                let child = t
                    .get(*first)
                    .ok_or_else(|| format!("`{}` is not a field", join(first)))?;
                walk(child, rest, join(first), out)
            }
            toml::Value::Array(a) => match first.parse::<usize>() {
                Ok(i) => {
                    let child = a.get(i).ok_or_else(|| {
                        format!(
                            "`{}`: index {i} out of range ({} entries)",
                            join(first),
                            a.len()
                        )
                    })?;
                    walk(child, rest, join(first), out)
                }
                Err(_) => {
                    if a.is_empty() {
                        return Err(format!("`{at}` has no entries"));
                    }
                    for (i, child) in a.iter().enumerate() {
                        walk(child, parts, join(&i.to_string()), out)?;
                    }
                    Ok(())
                }
            },
            _ => Err(format!("`{at}` is a value, not a table")),
        }
    }
    let parts: Vec<&str> = field.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err("empty path segment".into());
    }
    let mut out = Vec::new();
    walk(table, &parts, String::new(), &mut out)?;
    Ok(out)
}

fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn toml_number(x: f64) -> String {
    // A float literal TOML reads back as the same f64.
    let s = format!("{x:?}");
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

/// The override of one leaf: `path=value`, or — for one component of a point or range
/// (`dynamics.wind_mps.0`) — the whole array with that component replaced, since the
/// file may leave the array out.
fn override_line(table: &toml::Value, path: &str, value: String) -> String {
    if let Some((parent, idx)) = path.rsplit_once('.')
        && let Ok(i) = idx.parse::<usize>()
        && let Ok(found) = leaves(table, parent)
        && let [(_, toml::Value::Array(a))] = found.as_slice()
        && a.iter().all(|v| number(v).is_some())
    {
        let items: Vec<String> = a
            .iter()
            .enumerate()
            .map(|(k, v)| {
                if k == i {
                    value.clone()
                } else {
                    toml_number(number(v).expect("numbers"))
                }
            })
            .collect();
        return format!("{parent}=[{}]", items.join(", "));
    }
    format!("{path}={value}")
}

/// Whether `path` is a whole-number field of the scenario (a count).
fn is_count(path: &str) -> bool {
    crate::sim::scenario::FIELDS
        .iter()
        .any(|f| f.path == path && matches!(f.limit, crate::fields::Limit::Int(..)))
}

/// The overrides of one shift at one magnitude.
fn overrides_of(
    table: &toml::Value,
    leaves: &[(String, toml::Value)],
    apply: Apply,
    m: f64,
) -> std::result::Result<Vec<String>, String> {
    leaves
        .iter()
        .map(|(path, v)| {
            let range = match v {
                toml::Value::Array(a) if a.len() == 2 => Some([number(&a[0]), number(&a[1])]),
                _ => None,
            };
            let value = match (apply, number(v), range) {
                // A count takes a whole number, written as an integer.
                (Apply::Set, Some(_), _) if is_count(path) => {
                    if m.fract() != 0.0 || m < 0.0 {
                        return Err(format!("`{path}` is a count: {m} is not a whole number"));
                    }
                    format!("{}", m as i64)
                }
                (Apply::Set, Some(_), _) => toml_number(m),
                (Apply::Scale, Some(x), _) => toml_number(x * m),
                (Apply::Scale, None, Some([Some(a), Some(b)])) => {
                    format!("[{}, {}]", toml_number(a * m), toml_number(b * m))
                }
                (Apply::Widen, None, Some([Some(a), Some(b)])) => {
                    format!("[{}, {}]", toml_number(a - m), toml_number(b + m))
                }
                (Apply::Set, _, _) => {
                    return Err(format!("`{path}` is not a number: `set` needs one"));
                }
                (Apply::Scale, _, _) => {
                    return Err(format!(
                        "`{path}` is neither a number nor a range: `scale` needs one"
                    ));
                }
                (Apply::Widen, _, _) => {
                    return Err(format!(
                        "`{path}` is not a range [lo, hi]: `widen` needs one"
                    ));
                }
            };
            Ok(override_line(table, path, value))
        })
        .collect()
}

/// Every shifted case of `suite` on `exp` (loaded from `source` with `base` overrides),
/// each validated as an experiment; errors name the suite file, the shift and the field.
pub fn cases(
    suite: &SuiteFile,
    origin: &str,
    exp: &Experiment,
    load: &dyn Fn(&[String]) -> Result<Experiment>,
) -> Result<Vec<(ShiftedCase, Experiment)>> {
    let invalid = |i: usize, what: &str, message: String| Error::Invalid {
        origin: origin.to_string(),
        field: format!("shift[{i}].{what}"),
        message,
    };
    if suite.experiment != exp.scenario.name {
        return Err(Error::Invalid {
            origin: origin.to_string(),
            field: "experiment".into(),
            message: format!(
                "the suite is for `{}`, the assessment's experiment is `{}`",
                suite.experiment, exp.scenario.name
            ),
        });
    }
    let mut table = toml::Value::try_from(exp.scenario.as_ref())
        .map_err(|e| Error::Runtime(format!("the scenario as TOML: {e}")))?;
    // The counts a file may leave out stand at their values, so that a shift can set them
    // ("more intruders": `spawn.intruder_count`).
    if let Some(spawn) = table.get_mut("spawn").and_then(toml::Value::as_table_mut) {
        let counts = [
            ("intruder_count", exp.scenario.intruder_count()),
            ("obstacle_count", exp.scenario.obstacle_count()),
        ];
        for (key, n) in counts {
            spawn.entry(key).or_insert(toml::Value::Integer(n as i64));
        }
    }
    let mut out = Vec::new();
    for (i, s) in suite.shifts.iter().enumerate() {
        if s.magnitudes.is_empty() {
            return Err(invalid(i, "magnitudes", "no magnitude".into()));
        }
        if !s.inside.is_empty() && s.inside.len() != s.magnitudes.len() {
            return Err(invalid(
                i,
                "inside",
                format!(
                    "{} marks for {} magnitudes",
                    s.inside.len(),
                    s.magnitudes.len()
                ),
            ));
        }
        let found = leaves(&table, &s.field).map_err(|m| invalid(i, "field", m))?;
        for (k, &m) in s.magnitudes.iter().enumerate() {
            let bad = |why: &str| invalid(i, "magnitudes", format!("{m}: {why}"));
            // Every real of an experiment is 0 or a normal f32 (the simulation's precision).
            if !(m == 0.0 || (m.is_finite() && (m as f32).is_normal())) {
                return Err(bad("not representable as an f32"));
            }
            match s.apply {
                Apply::Scale if m <= 0.0 => return Err(bad("a scale must be above 0")),
                Apply::Widen if m < 0.0 => return Err(bad("a widening must be 0 or more")),
                _ => {}
            }
            let overrides =
                overrides_of(&table, &found, s.apply, m).map_err(|msg| invalid(i, "field", msg))?;
            let shifted = load(&overrides).map_err(|e| Error::Invalid {
                origin: origin.to_string(),
                field: format!("shift[{i}] (`{}` at {m})", s.name),
                message: e.to_string(),
            })?;
            out.push((
                ShiftedCase {
                    shift: s.name.clone(),
                    field: s.field.clone(),
                    apply: s.apply,
                    magnitude: m,
                    inside: s.inside.get(k).copied().unwrap_or(false),
                    overrides,
                },
                shifted,
            ));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> toml::Value {
        toml::from_str(
            "[goal]\nradius_m = 200.0\n[dynamics]\nwind_mps = [0.0, 0.0]\n\
             [[intruders]]\nspeed_mps = 20.0\nheading_deg = [-90.0, 0.0]\n\
             [[intruders]]\nspeed_mps = 15\nheading_deg = [0.0, 90.0]\n",
        )
        .unwrap()
    }

    #[test]
    fn shifts_become_overrides_of_every_entry() {
        let t = table();
        let l = leaves(&t, "intruders.speed_mps").unwrap();
        assert_eq!(l.len(), 2);
        assert_eq!(
            overrides_of(&t, &l, Apply::Set, 30.0).unwrap(),
            ["intruders.0.speed_mps=30.0", "intruders.1.speed_mps=30.0"]
        );
        assert_eq!(
            overrides_of(&t, &l, Apply::Scale, 1.5).unwrap(),
            ["intruders.0.speed_mps=30.0", "intruders.1.speed_mps=22.5"]
        );
        let h = leaves(&t, "intruders.1.heading_deg").unwrap();
        assert_eq!(
            overrides_of(&t, &h, Apply::Widen, 15.0).unwrap(),
            ["intruders.1.heading_deg=[-15.0, 105.0]"]
        );
        // One component of a point: the whole point, the other component kept.
        let w = leaves(&t, "dynamics.wind_mps.0").unwrap();
        assert_eq!(
            overrides_of(&t, &w, Apply::Set, 6.0).unwrap(),
            ["dynamics.wind_mps=[6.0, 0.0]"]
        );
    }

    #[test]
    fn bad_paths_and_kinds_are_named() {
        let t = table();
        assert!(
            leaves(&t, "goal.nope")
                .unwrap_err()
                .contains("`goal.nope` is not a field")
        );
        assert!(
            leaves(&t, "intruders.5.speed_mps")
                .unwrap_err()
                .contains("out of range")
        );
        assert!(leaves(&t, "goal..radius_m").unwrap_err().contains("empty"));
        let g = leaves(&t, "goal.radius_m").unwrap();
        assert!(
            overrides_of(&t, &g, Apply::Widen, 1.0)
                .unwrap_err()
                .contains("not a range")
        );
        let h = leaves(&t, "intruders.0.heading_deg").unwrap();
        assert!(
            overrides_of(&t, &h, Apply::Set, 1.0)
                .unwrap_err()
                .contains("not a number")
        );
    }
}
