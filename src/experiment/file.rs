//! The experiment file's two parts: the scenario's tables (read by the simulation layer's
//! [`Scenario`]) and the training tables (`[algorithm]`, `[network]`, `[run]`,
//! `[baselines]`, and the old `[ppo]`), each deserialised on its own and composed here.

use std::sync::Arc;

use serde::Deserialize;

use crate::agents::{AlgorithmConfig, Baselines, NetworkConfig};
use crate::experiment::{Experiment, RunConfig, legacy};
use crate::sim::Scenario;

/// The top-level keys of the training part.
pub const TRAINING_KEYS: &[&str] = &["algorithm", "network", "run", "baselines", "ppo"];

/// The training tables as a file gives them.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct Training {
    #[serde(default)]
    algorithm: AlgorithmConfig,
    #[serde(default)]
    network: NetworkConfig,
    #[serde(default)]
    run: RunConfig,
    #[serde(default)]
    baselines: Baselines,
    /// The old form, checked for syntax here and moved by [`legacy::upgrade`].
    #[serde(default)]
    ppo: Option<toml::Table>,
}

fn compose(scenario: Scenario, t: Training) -> Experiment {
    let default = (t.algorithm.kind.entry().default_networks)();
    Experiment {
        scenario: Arc::new(scenario),
        network: t.network.resolve(&default),
        algorithm: t.algorithm.resolved(),
        run: t.run,
        baselines: t.baselines,
    }
}

/// Parses an experiment file's text. Errors name the line and the key.
pub fn parse(text: &str) -> Result<Experiment, String> {
    use toml::de::{DeTable, Deserializer};
    // A randomised scenario: its distributions stand where values do, so they are taken
    // out first and the typed parse reads the nominal values (errors name the field).
    if let Ok(table) = toml::from_str::<toml::Table>(text) {
        let mut probe = table.clone();
        match crate::sim::scenario::random::extract(&mut probe) {
            Ok(found) if found.is_empty() => {}
            Ok(_) | Err(_) => {
                let mut table = table;
                legacy::upgrade(&mut table)?;
                return from_table(&table);
            }
        }
    }
    let fmt = |mut e: toml::de::Error| {
        e.set_input(Some(text));
        e.to_string().trim().to_string()
    };
    let root = DeTable::parse(text).map_err(fmt)?;
    let span = root.span();
    let (mut scenario, mut training) = (DeTable::new(), DeTable::new());
    for (k, v) in root.into_inner() {
        let key: &str = k.get_ref().as_ref();
        if TRAINING_KEYS.contains(&key) {
            training.insert(k, v);
        } else {
            scenario.insert(k, v);
        }
    }
    let part = |t| Deserializer::from(toml::Spanned::new(span.clone(), t));
    let s = Scenario::deserialize(part(scenario)).map_err(fmt)?;
    let t = Training::deserialize(part(training)).map_err(fmt)?;
    if t.ppo.is_none() {
        return Ok(compose(s, t));
    }
    // The old form: moved to the new homes, then read as the new form.
    let mut table: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
    legacy::upgrade(&mut table)?;
    from_table(&table)
}

/// Reads an experiment from its TOML table (the path of `--set` overrides; the old `[ppo]`
/// form must have been upgraded).
pub fn from_table(table: &toml::Table) -> Result<Experiment, String> {
    let mut table = table.clone();
    let randomize = crate::sim::scenario::random::extract(&mut table).map_err(|v| v.to_string())?;
    let (mut scenario, mut training) = (table.clone(), table);
    scenario.retain(|k, _| !TRAINING_KEYS.contains(&k));
    training.retain(|k, _| TRAINING_KEYS.contains(&k));
    let msg = |e: toml::de::Error| e.to_string().trim().to_string();
    let mut s = Scenario::deserialize(toml::Value::Table(scenario)).map_err(msg)?;
    s.randomize = randomize;
    let t = Training::deserialize(toml::Value::Table(training)).map_err(msg)?;
    if t.ppo.is_some() {
        return Err("the old `[ppo]` table must be upgraded first".into());
    }
    Ok(compose(s, t))
}
