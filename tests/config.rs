//! The configuration design: a scenario plus `[algorithm]`, `[network]`, `[run]` and
//! `[baselines]`; every old `[ppo]` form (files, shipped run configs, `--set ppo.…`) still
//! reads, into the same experiment; the field table covers every field and its limits.

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use workbench::agents::{Activation, AlgorithmKind, MlpSpec};
use workbench::experiment::{self, BUILTIN, Source, fields::SECTIONS, legacy};
use workbench::fields::Limit;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}

fn from_text(text: &str, set: &[&str]) -> workbench::Result<experiment::Experiment> {
    let source = Source {
        origin: "test.toml".into(),
        text: text.to_string(),
    };
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    experiment::from_source(&source, &set)
}

/// A paper file rewritten in the old form: its `[run]` and `[algorithm.ppo]` fields under
/// one `[ppo]` table, `hidden_units` for the width.
fn old_form(name: &str) -> String {
    let text = std::fs::read_to_string(repo().join(format!("experiments/{name}.toml"))).unwrap();
    let mut table: toml::Table = toml::from_str(&text).unwrap();
    let mut ppo = toml::Table::new();
    if let Some(toml::Value::Table(run)) = table.remove("run") {
        ppo.extend(run);
    }
    if let Some(toml::Value::Table(mut alg)) = table.remove("algorithm")
        && let Some(toml::Value::Table(p)) = alg.remove("ppo")
    {
        ppo.extend(p);
    }
    ppo.insert("hidden_units".into(), toml::Value::Integer(64));
    table.insert("ppo".into(), toml::Value::Table(ppo));
    toml::to_string(&table).unwrap()
}

#[test]
fn an_old_ppo_table_reads_as_the_new_form_of_the_same_experiment() {
    for (name, _) in BUILTIN {
        let now = common::exp(name, &[]);
        let old = from_text(&old_form(name), &[]).unwrap();
        assert_eq!(old, *now, "{name}");
        // Overrides apply to old files too, in either form.
        let a = from_text(
            &old_form(name),
            &["ppo.num_envs=4", "algorithm.ppo.update_epochs=3"],
        );
        let a = a.unwrap();
        assert_eq!(
            (a.algorithm.ppo.num_envs, a.algorithm.ppo.update_epochs),
            (4, 3)
        );
    }
}

#[test]
fn every_shipped_run_config_loads_in_either_form() {
    let root = repo().join("experiments/trained");
    let mut n = 0;
    for (name, _) in BUILTIN {
        for run in workbench::app::run_dir::shipped_runs(&root, name) {
            let stored = run.read_experiment().unwrap();
            assert_eq!(stored.name(), *name);
            assert_eq!(stored.kind(), AlgorithmKind::Ppo);
            // Written back in the new form, it reads as the same experiment.
            let again = from_text(&stored.to_toml(), &[]).unwrap();
            assert_eq!(again, stored, "{}", run.path().display());
            n += 1;
        }
    }
    assert_eq!(n, 18, "three seeds of six cases");
}

/// Reads one field of an experiment as text.
type Getter = fn(&experiment::Experiment) -> String;

#[test]
fn every_old_set_key_lands_in_its_new_home() {
    let cases: &[(&str, &str, Getter)] = &[
        ("ppo.total_timesteps=4096", "4096", |e| {
            e.run.total_timesteps.to_string()
        }),
        ("ppo.threads=1", "Some(1)", |e| {
            format!("{:?}", e.run.threads)
        }),
        ("ppo.checkpoint_every=7", "7", |e| {
            e.run.checkpoint_every.to_string()
        }),
        ("ppo.checkpoint_every_s=2.5", "2.5", |e| {
            e.run.checkpoint_every_s.to_string()
        }),
        ("ppo.eval_every=0", "0", |e| e.run.eval_every.to_string()),
        ("ppo.eval_episodes=9", "9", |e| {
            e.run.eval_episodes.to_string()
        }),
        ("ppo.num_envs=4", "4", |e| {
            e.algorithm.ppo.num_envs.to_string()
        }),
        ("ppo.gamma=0.9", "0.9", |e| {
            e.algorithm.ppo.gamma.to_string()
        }),
        ("ppo.target_kl=0.02", "Some(0.02)", |e| {
            format!("{:?}", e.algorithm.ppo.target_kl)
        }),
        ("ppo.hidden_units=64", "[64, 64]/[64, 64]", |e| {
            format!("{:?}/{:?}", e.network.actor.hidden, e.network.critic.hidden)
        }),
        ("run.total_timesteps=4096", "4096", |e| {
            e.run.total_timesteps.to_string()
        }),
        ("algorithm.ppo.num_envs=4", "4", |e| {
            e.algorithm.ppo.num_envs.to_string()
        }),
        ("algorithm.kind=\"ppo\"", "Ppo", |e| {
            format!("{:?}", e.kind())
        }),
    ];
    for (set, want, get) in cases {
        let e = common::exp("static_circle", &[set]);
        assert_eq!(get(&e), *want, "{set}");
    }
    // Every old field has a home that a test above reaches, or is PPO's own.
    for (old, _) in legacy::MOVED {
        assert!(
            cases
                .iter()
                .any(|(s, _, _)| s.starts_with(&format!("ppo.{old}="))),
            "ppo.{old}"
        );
    }
}

#[test]
fn a_field_set_in_both_forms_is_refused_naming_both() {
    let text = format!(
        "{}\n[ppo]\nnum_envs = 4\n",
        std::fs::read_to_string(repo().join("experiments/static_circle.toml")).unwrap()
    );
    let e = from_text(&text, &[]).unwrap_err().to_string();
    assert!(
        e.contains("ppo.num_envs") && e.contains("algorithm.ppo.num_envs"),
        "{e}"
    );
}

#[test]
fn a_missing_network_table_is_the_algorithms_default_and_a_given_one_wins() {
    let e = common::exp("static_circle", &[]);
    assert_eq!(e.network.actor, MlpSpec::uniform(2, 64, Activation::Tanh));
    assert_eq!(e.network.critic, e.network.actor);
    let w = common::exp("static_circle", &["network.hidden=[32, 32]"]);
    assert_eq!(w.network.actor.hidden, [32, 32]);
    assert!(w.to_toml().contains("[network]"), "{}", w.to_toml());
}

#[test]
fn bad_training_tables_are_refused_naming_the_field() {
    for (set, needles) in [
        ("algorithm.kind=\"sarsa\"", &["unknown variant `sarsa`"][..]),
        ("algorithm.ppo.num_envz=3", &["unknown field `num_envz`"]),
        ("network.hidden=[]", &["network.hidden", "at least one"]),
        ("network.hidden=[64, 0]", &["network.hidden", "entry 1"]),
        (
            "network.activation=\"sigmoid\"",
            &["unknown variant `sigmoid`"],
        ),
        ("network.actor.width=3", &["unknown field `width`"]),
        ("run.threads=0", &["run.threads", "1..=1024"]),
        ("run.eval_episodes=0", &["run.eval_episodes"]),
        ("runs.threads=1", &["unknown field `runs`"]),
        (
            "baselines.velocity_obstacle.horizon_s=0",
            &["baselines.velocity_obstacle.horizon_s"],
        ),
    ] {
        let e = experiment::load(
            "static_circle",
            &repo().join("experiments"),
            &[set.to_string()],
        )
        .unwrap_err()
        .to_string();
        for n in needles {
            assert!(e.contains(n), "{set}: `{n}` missing from {e}");
        }
    }
}

#[test]
fn file_errors_in_training_tables_carry_their_line() {
    let text = std::fs::read_to_string(repo().join("experiments/static_circle.toml")).unwrap();
    let bad = text.replace("num_envs = 32", "num_envs = \"many\"");
    let e = from_text(&bad, &[]).unwrap_err().to_string();
    assert!(e.contains("line") && e.contains("num_envs"), "{e}");
}

/// Every leaf of every built-in experiment's resolved form, as table paths (`[]` for
/// array entries).
fn leaves(v: &toml::Value, at: String, out: &mut BTreeSet<String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let p = if at.is_empty() {
                    k.clone()
                } else {
                    format!("{at}.{k}")
                };
                leaves(v, p, out);
            }
        }
        toml::Value::Array(a) if a.iter().all(|x| x.is_table()) && !a.is_empty() => {
            for x in a {
                leaves(x, format!("{at}[]"), out);
            }
        }
        _ => {
            out.insert(at);
        }
    }
}

#[test]
fn the_field_table_covers_every_field_of_every_experiment() {
    let table: BTreeSet<String> = SECTIONS
        .iter()
        .flat_map(|s| s.fields.iter().map(move |f| s.path_of(f)))
        .collect();
    let mut seen = BTreeSet::new();
    for (name, _) in BUILTIN {
        let e = common::exp(name, &[]);
        let v: toml::Value = toml::from_str(&e.to_toml()).unwrap();
        leaves(&v, String::new(), &mut seen);
    }
    let missing: Vec<_> = seen.iter().filter(|p| !table.contains(*p)).collect();
    assert!(
        missing.is_empty(),
        "fields without a row in the table: {missing:?}"
    );
    // Every field has a unit and a meaning; every choice lists its words.
    for s in SECTIONS {
        for f in s.fields {
            assert!(!f.doc.is_empty() && !f.unit.is_empty(), "{}", s.path_of(f));
            if let Limit::Choice(words) = f.limit {
                assert!(!words.is_empty(), "{}", s.path_of(f));
            }
        }
    }
}

#[test]
fn the_field_table_gives_each_default_from_its_tables_default() {
    let default = |path: &str| {
        SECTIONS
            .iter()
            .flat_map(|s| s.fields.iter().map(move |f| (s, f)))
            .find(|(s, f)| s.path_of(f) == path)
            .and_then(|(s, f)| s.default_of(f))
    };
    assert_eq!(default("dynamics.dt_s"), Some(toml::Value::Float(1.0)));
    assert_eq!(
        default("uncertainty.kind"),
        Some(toml::Value::String("none".into()))
    );
    assert_eq!(
        default("algorithm.kind"),
        Some(toml::Value::String("ppo".into()))
    );
    assert_eq!(
        default("algorithm.ppo.gamma"),
        Some(toml::Value::Float(0.99))
    );
    assert_eq!(
        default("run.total_timesteps"),
        Some(toml::Value::Integer(1_000_000))
    );
    assert_eq!(
        default("baselines.velocity_obstacle.heading_samples"),
        Some(toml::Value::Integer(25))
    );
    // Required fields and optional ones without a value have none.
    assert_eq!(default("map.x_m"), None);
    assert_eq!(default("algorithm.ppo.target_kl"), None);
    assert_eq!(default("run.threads"), None);
}
