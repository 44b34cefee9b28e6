//! Experiment files: every shipped case parses and validates; overrides change fields.

mod common;

use std::path::Path;

use workbench::experiment::{self, BUILTIN};
use workbench::sim::scenario::{Obstacle, Protocol};

#[test]
fn every_shipped_experiment_is_valid_and_matches_its_file_name() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments");
    for (name, _) in BUILTIN {
        let exp = experiment::load(name, &dir, &[]).unwrap();
        assert_eq!(exp.scenario.name, *name);
        // The built-in copy equals the file.
        let builtin = experiment::load(name, Path::new("/nonexistent"), &[]).unwrap();
        assert_eq!(exp, builtin);
    }
}

#[test]
fn paper_numbers_are_in_the_files() {
    let c = common::exp("static_circle", &[]);
    assert_eq!(c.scenario.obstacles.len(), 4);
    assert_eq!(
        c.scenario.obstacles[1],
        Obstacle::Circle {
            center_m: [2720.0, 1440.0],
            radius_m: 300.0
        }
    );
    assert_eq!(c.scenario.observation_dim(), 11);
    assert_eq!(c.scenario.action_dim(), 1);
    let s = common::exp("moving_stochastic", &[]);
    assert_eq!(s.scenario.observation_dim(), 26);
    assert_eq!(
        (
            s.scenario.reward.c_g,
            s.scenario.reward.c_0,
            s.scenario.reward.c_1,
            s.scenario.reward.c_2,
            s.scenario.reward.c_3
        ),
        (0.007, 0.15, 17.0, 0.1, 12.0)
    );
    let d = common::exp("moving_deterministic", &[]);
    assert_eq!(d.scenario.action_dim(), 2);
    assert_eq!(
        (
            d.scenario.reward.c_g,
            d.scenario.reward.c_0,
            d.scenario.reward.c_1
        ),
        (0.22, 0.05, 3.0)
    );
    assert_eq!(
        common::exp("static_circle_inflated", &[])
            .scenario
            .safety
            .separation_m,
        75.0
    );
}

#[test]
fn overrides_set_nested_and_indexed_fields() {
    let e = common::exp(
        "moving_stochastic",
        &[
            "reward.c_g=0.01",
            "intruders.1.speed_mps=25",
            "evaluation.protocol.episodes=20",
            "map.clamp=true",
        ],
    );
    assert_eq!(e.scenario.reward.c_g, 0.01);
    assert_eq!(e.scenario.intruders[1].speed_mps, 25.0);
    assert!(e.scenario.map.clamp);
    assert_eq!(
        e.scenario.evaluation.protocol,
        Protocol::SeededEpisodes { episodes: 20 }
    );
}

#[test]
fn resolved_config_round_trips_through_toml() {
    let e = common::exp("static_rect", &["reward.c_0=0.07"]);
    let text = e.to_toml();
    let source = experiment::Source {
        origin: "round trip".into(),
        text,
    };
    let back = experiment::from_source(&source, &[]).unwrap();
    assert_eq!(*e, back);
}

#[test]
fn wilson_intervals_match_hand_computed_values() {
    use workbench::protocol::wilson_interval;
    // 160 / 160: the lower end (n / (n + z²)) = 160 / 163.84 = 0.97656.
    let [lo, hi] = wilson_interval(160, 160);
    assert!((lo - 0.976_56).abs() < 1e-4 && hi == 1.0, "{lo} {hi}");
    // 0 / 160 mirrors it.
    let [lo, hi] = wilson_interval(0, 160);
    assert!(lo == 0.0 && (hi - 0.023_44).abs() < 1e-4, "{lo} {hi}");
    // 499 / 500: centre (499 + 1.9208) / 503.8415, half-width 1.96 / 503.8415 · √(0.998 + 0.9604).
    let [lo, hi] = wilson_interval(499, 500);
    let c = (499.0 + 1.920_729) / 503.841_459;
    let h = 1.959_964 / 503.841_459 * (499.0 * 1.0 / 500.0 + 0.960_365f64).sqrt();
    assert!(
        (lo - (c - h)).abs() < 1e-6 && (hi - (c + h).min(1.0)).abs() < 1e-6,
        "{lo} {hi}"
    );
    assert!((lo - 0.9888).abs() < 1e-3, "{lo}");
    // Half of 100: symmetric around 0.5.
    let [lo, hi] = wilson_interval(50, 100);
    assert!(
        (lo + hi - 1.0).abs() < 1e-12 && (lo - 0.4038).abs() < 1e-3,
        "{lo} {hi}"
    );
}

#[test]
fn a_goal_region_inside_a_separation_zone_is_refused_by_its_exact_depth() {
    let load = |set: &[&str]| {
        let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        experiment::load(
            "static_rect",
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments"),
            &set,
        )
    };
    // obstacles[0] is x 720–1600, y 1440–1680. A goal at (1000, 1500) lies 60 m deep.
    let inside = |r: &str| {
        load(&[
            "goal.position_m=[1000.0, 1500.0]",
            &format!("goal.radius_m={r}"),
        ])
    };
    let e = inside("50").unwrap_err().to_string();
    assert!(e.contains("`goal`") && e.contains("obstacles[0]"), "{e}");
    assert!(inside("70").is_ok(), "a 70 m region reaches 10 m out of it");
    // Off the corner (720, 1440) by (20, 20) m, with a 100 m separation: the rounded zone
    // is 100 − 20·√2 = 71.7 m deep there (the square grown box would say 80 m).
    let corner = |r: &str| {
        load(&[
            "safety.separation_m=100",
            "goal.position_m=[700.0, 1420.0]",
            &format!("goal.radius_m={r}"),
        ])
    };
    assert!(corner("70").is_err());
    assert!(
        corner("75").is_ok(),
        "71.7 m deep: a 75 m region reaches out"
    );
}
