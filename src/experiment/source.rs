//! Where experiments come from: files (`experiments/<name>.toml` or a path), the built-in
//! copies of the paper cases, and `--set key=value` overrides — parsed, overridden and
//! validated before any work.

use std::path::Path;

use crate::error::{Error, Result};
use crate::experiment::Experiment;

/// The experiment files shipped in `experiments/`, compiled into the binary so that every
/// paper case runs from any working directory.
pub const BUILTIN: &[(&str, &str)] = &[
    (
        "static_circle",
        include_str!("../../experiments/static_circle.toml"),
    ),
    (
        "static_rect",
        include_str!("../../experiments/static_rect.toml"),
    ),
    (
        "static_circle_noisy_position",
        include_str!("../../experiments/static_circle_noisy_position.toml"),
    ),
    (
        "static_circle_inflated",
        include_str!("../../experiments/static_circle_inflated.toml"),
    ),
    (
        "moving_stochastic",
        include_str!("../../experiments/moving_stochastic.toml"),
    ),
    (
        "moving_deterministic",
        include_str!("../../experiments/moving_deterministic.toml"),
    ),
];

/// Where an experiment came from, for error messages.
#[derive(Debug, Clone)]
pub struct Source {
    /// File path, or `built-in <name>`.
    pub origin: String,
    /// The TOML text.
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

/// Parses, overrides and validates an experiment from its text: the file first on its own
/// (its errors carry line numbers), then with each override in order.
pub fn from_source(source: &Source, overrides: &[String]) -> Result<Experiment> {
    let parse_err = |message: String| Error::Parse {
        origin: source.origin.clone(),
        message,
    };
    let exp = crate::experiment::file::parse(&source.text).map_err(parse_err)?;
    exp.check(&source.origin)?;
    if overrides.is_empty() {
        return Ok(exp);
    }
    let mut table: toml::Table =
        toml::from_str(&source.text).map_err(|e| parse_err(e.to_string().trim().to_string()))?;
    crate::experiment::legacy::upgrade(&mut table).map_err(parse_err)?;
    for spec in overrides {
        apply_override(&mut table, spec)?;
        crate::experiment::file::from_table(&table).map_err(|message| Error::Override {
            spec: spec.clone(),
            message,
        })?;
    }
    let exp = crate::experiment::file::from_table(&table).expect("checked above");
    let origin = format!("{} with --set {}", source.origin, overrides.join(" --set "));
    exp.check(&origin)?;
    Ok(exp)
}

/// Applies `a.b.c=value` to a TOML table. The value is parsed as a TOML value (`0.01`,
/// `true`, `[1, 2]`, `"text"`); a bare word that is not valid TOML is taken as a string.
/// Arrays of tables are addressed by index: `obstacles.0.radius_m=300`. Keys of the old
/// `[ppo]` table (`ppo.num_envs`, `ppo.threads` …) set their new homes.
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
    let (key, value) = crate::experiment::legacy::translate_key(key, parse_value(raw));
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

/// Lists `(name, summary)` for every available experiment; broken files are listed with
/// their error instead of a summary.
pub fn list(dir: &Path) -> Vec<(String, std::result::Result<String, String>)> {
    available(dir)
        .into_iter()
        .map(|name| {
            let summary = load(&name, dir, &[])
                .map(|e| e.scenario.summary.clone())
                .map_err(|e| e.to_string());
            (name, summary)
        })
        .collect()
}
