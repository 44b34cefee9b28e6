//! The classical baselines on the paper's protocols: ORCA (projected onto the turn limit)
//! against the planner and the straight flight it must beat, deterministically.

mod common;

use workbench::agents::{BASELINES, baseline};
use workbench::protocol::evaluate;

fn successes(case: &str, name: &str) -> (usize, usize) {
    let exp = common::exp(case, &[]);
    let mut policy = baseline(name, &exp.scenario, &exp.baselines).unwrap();
    let (s, _) = evaluate(&exp, policy.as_mut());
    (s.successes, s.episodes)
}

#[test]
fn orca_flies_the_static_cases_clean_and_beats_the_straight_flight_among_intruders() {
    // Circles and rectangles (a disc of the margin at the nearest point) with position
    // noise or without: every one of the 160 boundary starts.
    for case in [
        "static_circle",
        "static_rect",
        "static_circle_noisy_position",
    ] {
        assert_eq!(successes(case, "orca"), (160, 160), "{case}");
    }
    // Stochastic intruders: the projection voids ORCA's guarantee, but it still keeps
    // nearly every episode clear (493 / 500 when written), where the straight flight
    // keeps 200.
    let (orca, n) = successes("moving_stochastic", "orca");
    let (straight, _) = successes("moving_stochastic", "straight");
    assert_eq!(n, 500);
    assert!(
        orca >= 480 && straight <= 250,
        "orca {orca}, straight {straight}"
    );
    // Speed control: the deterministic intruders with the speed range reachable.
    assert_eq!(successes("moving_deterministic", "orca"), (500, 500));
}

#[test]
fn every_baseline_is_deterministic_and_echoes_its_tuning() {
    let exp = common::exp("moving_stochastic", &["evaluation.protocol.episodes=40"]);
    for b in BASELINES {
        let run = || {
            let mut p = baseline(b.name, &exp.scenario, &exp.baselines).unwrap();
            evaluate(&exp, p.as_mut()).0
        };
        let (a, again) = (run(), run());
        assert_eq!(
            serde_json::to_string(&a).unwrap(),
            serde_json::to_string(&again).unwrap(),
            "{}",
            b.name
        );
    }
    let tuned = common::exp(
        "moving_stochastic",
        &[
            "baselines.orca.time_horizon_s=12.5",
            "evaluation.protocol.episodes=4",
        ],
    );
    let mut p = baseline("orca", &tuned.scenario, &tuned.baselines).unwrap();
    let s = evaluate(&tuned, p.as_mut()).0;
    let json = serde_json::to_value(&s).unwrap();
    assert_eq!(json["policy_settings"]["time_horizon_s"], 12.5, "{json}");
}
