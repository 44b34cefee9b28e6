//! The field table: every experiment-file field as data — its path, unit, limit and meaning.
//! Each layer declares the fields it owns ([`crate::sim::scenario::FIELDS`], PPO's, the
//! network's, the run's, the baselines'); [`crate::experiment::fields::SECTIONS`] puts them
//! under their tables. Validation checks a resolved experiment against this table, and the
//! generated reference prints it, so a limit is written once.
//!
//! Paths are dotted keys of the TOML form; `[]` walks every entry of an array
//! (`obstacles[].radius_m`), and an error names the entry (`obstacles[2].radius_m`). A field
//! that a file leaves out and that has no default (an optional value, a tagged variant's
//! field of another variant) is simply not checked.

use std::fmt;

/// A bound on one real number. Every real must be finite and representable in f32, the
/// simulation's and the networks' precision (0 or a normal f32), before its bound applies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Real {
    /// `|v| ≤ max`.
    Magnitude(f64),
    /// `lo ≤ v ≤ hi`.
    Within(f64, f64),
    /// `min ≤ v` and `|v| ≤ max`.
    AtLeast(f64, f64),
    /// `v > 0` (any positive normal f32).
    Positive,
    /// `v = 0` or `v > 0` (a positive normal f32).
    ZeroOrPositive,
}

/// What values a field takes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Limit {
    /// A real number.
    Real(Real),
    /// Two reals `[lo, hi]`, each bounded, with `lo < hi` (`strict`) or `lo ≤ hi`.
    Interval {
        /// The bound on each end.
        each: Real,
        /// Whether the interval must have a positive width.
        strict: bool,
    },
    /// Two reals `[x, y]` (a point), each bounded.
    Point(Real),
    /// An integer within `min..=max`.
    Int(i64, i64),
    /// A non-empty list of at most `max_len` integers, each within `min..=max`.
    Ints {
        /// Longest list.
        max_len: usize,
        /// Smallest entry.
        min: i64,
        /// Largest entry.
        max: i64,
    },
    /// An array of tables with at most this many entries.
    Count(usize),
    /// One of these words (serde checks it on parsing; listed for the reference).
    Choice(&'static [&'static str]),
    /// `true` or `false`.
    Flag,
    /// Non-empty text.
    Text,
    /// Any text.
    AnyText,
}

impl Limit {
    /// A real number above 0.
    pub const POSITIVE: Limit = Limit::Real(Real::Positive);
    /// A real number of at least 0.
    pub const ZERO_OR_POSITIVE: Limit = Limit::Real(Real::ZeroOrPositive);
    /// A real number within [0, 1].
    pub const UNIT: Limit = Limit::Real(Real::Within(0.0, 1.0));
}

/// One field of the experiment file.
#[derive(Debug, Clone, Copy)]
pub struct Field {
    /// Dotted path inside its section (`dt_s`, `protocol.spacing_m`, `[]` for arrays).
    pub path: &'static str,
    /// Unit (`m`, `s`, `m/s`, `deg`, `steps`, `-` for none).
    pub unit: &'static str,
    /// Values it takes.
    pub limit: Limit,
    /// What it means (one line for the reference).
    pub doc: &'static str,
}

impl Field {
    /// A field.
    pub const fn new(
        path: &'static str,
        unit: &'static str,
        limit: Limit,
        doc: &'static str,
    ) -> Field {
        Field {
            path,
            unit,
            limit,
            doc,
        }
    }
}

/// A table of the file: a key prefix (`""` for the top level, `algorithm.ppo`, `run` …) and
/// the fields under it.
#[derive(Debug, Clone, Copy)]
pub struct Section {
    /// Dotted prefix of every field's path.
    pub prefix: &'static str,
    /// What the table is (one line for the reference).
    pub about: &'static str,
    /// Its fields.
    pub fields: &'static [Field],
    /// The TOML form of the table's `Default` (its fields' defaults: one owner, the
    /// `Default` impls); `None` for a table a file must give.
    pub defaults: Option<fn() -> toml::Value>,
}

impl Section {
    /// The default of `field` (from [`Section::defaults`]); `None` when the file must give
    /// it, or when it is optional with no value (e.g. `target_kl`).
    pub fn default_of(&self, field: &Field) -> Option<toml::Value> {
        let root = (self.defaults?)();
        let mut found = Vec::new();
        lookup(&root, field.path, String::new(), &mut found);
        found.into_iter().next().map(|(_, v)| v.clone())
    }

    /// The full dotted path of `field`.
    pub fn path_of(&self, field: &Field) -> String {
        if self.prefix.is_empty() {
            field.path.to_string()
        } else {
            format!("{}.{}", self.prefix, field.path)
        }
    }
}

/// A value that breaks its field's limit: the concrete field (`obstacles[1].radius_m`) and
/// what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct Violation {
    /// Dotted path with array indices.
    pub field: String,
    /// What is wrong, with the value.
    pub message: String,
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "field `{}`: {}", self.field, self.message)
    }
}

/// Checks every field of `sections` found in `root` (the TOML form of a resolved
/// experiment); the first violation in table order.
pub fn check(root: &toml::Value, sections: &[Section]) -> Result<(), Violation> {
    for section in sections {
        for field in section.fields {
            let path = section.path_of(field);
            let mut found = Vec::new();
            lookup(root, &path, String::new(), &mut found);
            for (at, value) in found {
                check_value(value, &field.limit, field.unit)
                    .map_err(|message| Violation { field: at, message })?;
            }
        }
    }
    Ok(())
}

/// Every value at `path` (with `[]` expanded), with its concrete name.
fn lookup<'a>(
    node: &'a toml::Value,
    path: &str,
    at: String,
    out: &mut Vec<(String, &'a toml::Value)>,
) {
    if path.is_empty() {
        out.push((at, node));
        return;
    }
    let (head, rest) = match path.split_once('.') {
        Some((h, r)) => (h, r),
        None => (path, ""),
    };
    let (key, each) = match head.strip_suffix("[]") {
        Some(k) => (k, true),
        None => (head, false),
    };
    let Some(child) = node.as_table().and_then(|t| t.get(key)) else {
        return;
    };
    let name = if at.is_empty() {
        key.to_string()
    } else {
        format!("{at}.{key}")
    };
    if each {
        if let Some(items) = child.as_array() {
            for (i, item) in items.iter().enumerate() {
                lookup(item, rest, format!("{name}[{i}]"), out);
            }
        }
    } else {
        lookup(child, rest, name, out);
    }
}

fn as_real(v: &toml::Value) -> Result<f64, String> {
    match v {
        toml::Value::Float(f) => Ok(*f),
        toml::Value::Integer(i) => Ok(*i as f64),
        other => Err(format!("expected a number, got {other}")),
    }
}

fn check_value(v: &toml::Value, limit: &Limit, unit: &str) -> Result<(), String> {
    match limit {
        Limit::Real(r) => check_real(as_real(v)?, r, unit),
        Limit::Point(r) | Limit::Interval { each: r, .. } => {
            let items = v.as_array().ok_or("expected [a, b]")?;
            let pair: Vec<f64> = items.iter().map(as_real).collect::<Result<_, _>>()?;
            if pair.len() != 2 {
                return Err(format!("expected exactly 2 numbers, got {}", pair.len()));
            }
            for &x in &pair {
                check_real(x, r, unit)?;
            }
            if let Limit::Interval { strict, .. } = limit {
                let bad = if *strict {
                    pair[0] >= pair[1]
                } else {
                    pair[0] > pair[1]
                };
                if bad {
                    let op = if *strict { "<" } else { "<=" };
                    return Err(format!(
                        "empty range [{}, {}]: need lower {op} upper",
                        pair[0], pair[1]
                    ));
                }
            }
            Ok(())
        }
        Limit::Int(lo, hi) => {
            let i = v.as_integer().ok_or("expected an integer")?;
            if !(*lo..=*hi).contains(&i) {
                return Err(format!("must be within {lo}..={hi}, got {i}"));
            }
            Ok(())
        }
        Limit::Ints { max_len, min, max } => {
            let items = v.as_array().ok_or("expected a list of integers")?;
            if items.is_empty() {
                return Err("must list at least one entry".into());
            }
            if items.len() > *max_len {
                return Err(format!("{} entries; at most {max_len}", items.len()));
            }
            for (k, item) in items.iter().enumerate() {
                let i = item.as_integer().ok_or("expected integers")?;
                if !(*min..=*max).contains(&i) {
                    return Err(format!("entry {k} must be within {min}..={max}, got {i}"));
                }
            }
            Ok(())
        }
        Limit::Count(max) => {
            let n = v.as_array().map_or(0, Vec::len);
            if n > *max {
                return Err(format!("{n} entries; at most {max}"));
            }
            Ok(())
        }
        Limit::Text => match v.as_str() {
            Some(s) if !s.trim().is_empty() => Ok(()),
            _ => Err("must not be empty".into()),
        },
        Limit::Choice(words) => match v.as_str() {
            Some(s) if words.contains(&s) => Ok(()),
            _ => Err(format!("must be one of {}", words.join(", "))),
        },
        Limit::Flag | Limit::AnyText => Ok(()),
    }
}

/// Whether `v` is 0 or a normal f32 (the networks' and the simulation's precision).
pub fn f32_representable(v: f64) -> bool {
    let f = v as f32;
    f.is_finite() && (v == 0.0 || f.is_normal())
}

fn check_real(v: f64, r: &Real, unit: &str) -> Result<(), String> {
    let unit = if unit == "-" {
        String::new()
    } else {
        format!(" {unit}")
    };
    let range = match r {
        Real::Within(lo, hi) => format!(": must be within [{lo}, {hi}]"),
        _ => String::new(),
    };
    if !v.is_finite() {
        return Err(format!("{v} is not a finite number{range}"));
    }
    if !f32_representable(v) {
        return Err(format!(
            "{v:e} cannot be represented in f32, the simulation's precision \
             (magnitude 0 or within {:e}..{:e})",
            f32::MIN_POSITIVE,
            f32::MAX
        ));
    }
    match *r {
        Real::Magnitude(max) if v.abs() > max => Err(format!("|{v:e}| exceeds the limit {max:e}")),
        Real::Within(lo, hi) if !(lo..=hi).contains(&v) => {
            Err(format!("must be within [{lo}, {hi}], got {v}"))
        }
        Real::AtLeast(_, max) if v.abs() > max => Err(format!("|{v:e}| exceeds the limit {max:e}")),
        Real::AtLeast(min, _) if v < min => Err(format!("must be >= {min}{unit}, got {v}")),
        Real::Positive if v <= 0.0 => Err(format!("must be a number > 0, got {v}")),
        Real::ZeroOrPositive if v < 0.0 => Err(format!("must be 0 or a number > 0, got {v}")),
        _ => Ok(()),
    }
}

impl fmt::Display for Real {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Real::Magnitude(max) => write!(f, "|x| ≤ {max:e}"),
            Real::Within(lo, hi) => write!(f, "[{lo}, {hi}]"),
            Real::AtLeast(min, max) => write!(f, "[{min}, {max:e}]"),
            Real::Positive => write!(f, "> 0"),
            Real::ZeroOrPositive => write!(f, "≥ 0"),
        }
    }
}

impl fmt::Display for Limit {
    /// The limit as the reference prints it.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Limit::Real(r) => write!(f, "{r}"),
            Limit::Interval { each, strict } => {
                write!(
                    f,
                    "[lo, hi], each {each}, lo {} hi",
                    if *strict { "<" } else { "≤" }
                )
            }
            Limit::Point(r) => write!(f, "[x, y], each {r}"),
            Limit::Int(lo, hi) => write!(f, "{lo}..={hi}"),
            Limit::Ints { max_len, min, max } => {
                write!(f, "1 to {max_len} integers, each {min}..={max}")
            }
            Limit::Count(max) => write!(f, "at most {max} entries"),
            Limit::Choice(words) => write!(f, "{}", words.join(" | ")),
            Limit::Flag => write!(f, "true | false"),
            Limit::Text => write!(f, "non-empty text"),
            Limit::AnyText => write!(f, "text"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FIELDS: &[Field] = &[
        Field::new("a", "m", Limit::Real(Real::Within(0.0, 1.0)), ""),
        Field::new("list[].r", "m", Limit::Real(Real::AtLeast(1.0, 10.0)), ""),
        Field::new(
            "span",
            "m",
            Limit::Interval {
                each: Real::Magnitude(5.0),
                strict: true,
            },
            "",
        ),
    ];
    const SECTIONS: &[Section] = &[Section {
        prefix: "t",
        about: "",
        fields: FIELDS,
        defaults: None,
    }];

    fn root(text: &str) -> toml::Value {
        toml::Value::Table(toml::from_str(text).unwrap())
    }

    #[test]
    fn violations_name_the_concrete_field_and_the_bound() {
        let ok = root("[t]\na = 0.5\nspan = [0, 1]\n[[t.list]]\nr = 2\n");
        assert_eq!(check(&ok, SECTIONS), Ok(()));
        let bad = root("[t]\na = 0.5\n[[t.list]]\nr = 2\n[[t.list]]\nr = 0.5\n");
        let v = check(&bad, SECTIONS).unwrap_err();
        assert_eq!(v.field, "t.list[1].r");
        assert_eq!(v.message, "must be >= 1 m, got 0.5");
        let v = check(&root("[t]\na = 2.0\n"), SECTIONS).unwrap_err();
        assert_eq!(
            (v.field.as_str(), v.message.as_str()),
            ("t.a", "must be within [0, 1], got 2")
        );
        let v = check(&root("[t]\nspan = [1, 1]\n"), SECTIONS).unwrap_err();
        assert!(v.message.contains("empty range"), "{v}");
        let v = check(&root("[t]\nspan = [1, 9]\n"), SECTIONS).unwrap_err();
        assert!(v.message.contains("exceeds the limit"), "{v}");
        let v = check(&root("[t]\na = 1e-300\n"), SECTIONS).unwrap_err();
        assert!(v.message.contains("f32"), "{v}");
        let v = check(&root("[t]\na = nan\n"), SECTIONS).unwrap_err();
        assert!(
            v.message
                .contains("not a finite number: must be within [0, 1]"),
            "{v}"
        );
    }

    #[test]
    fn absent_fields_are_not_checked() {
        assert_eq!(check(&root("[u]\nx = 1\n"), SECTIONS), Ok(()));
    }
}
