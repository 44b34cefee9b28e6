//! Rewards at hand-picked states against hand-computed values (paper eqs. 13 and 14).

mod common;

use workbench::sim::reward::RewardInput;

fn input(dg: f64, ds: &[f64], conflict: bool, goal: bool) -> RewardInput<'_> {
    RewardInput {
        goal_distance_m: dg,
        intruder_distances_m: ds,
        conflict,
        goal,
        turn_deg: 0.0,
        speed_change_mps: 0.0,
    }
}

#[test]
fn static_reward_matches_eq_13() {
    let r = &common::exp("static_circle", &[]).scenario.reward;
    // d_g = 1000 m = 100 px: −0.001·100 − 0.05 = −0.15.
    assert!((r.step(input(1000.0, &[], false, false)) - (-0.15)).abs() < 1e-12);
    // Conflict: −0.15 − 16.
    assert!((r.step(input(1000.0, &[], true, false)) - (-16.15)).abs() < 1e-12);
    // Goal state: +10.
    assert_eq!(r.step(input(350.0, &[], false, true)), 10.0);
    // d_g = 2500 m = 250 px: −0.25 − 0.05.
    assert!((r.step(input(2500.0, &[], false, false)) - (-0.30)).abs() < 1e-12);
    // Conflict inside the goal region is paid as a conflict: −0.001·35 − 0.05 − 16.
    assert!((r.step(input(350.0, &[], true, true)) - (-16.085)).abs() < 1e-12);
}

#[test]
fn intruder_reward_matches_eq_14_stochastic_coefficients() {
    let r = &common::exp("moving_stochastic", &[]).scenario.reward;
    // d_g = 150 px, intruders at 12 px (arctan term at its centre), 100 px, 22 px, conflict:
    // (−0.007·150 − 0.15 + 17·(0 − π/2) + 17·(atan(8.8) − π/2) + 17·(atan(1) − π/2) − 180) / 100
    let v = r.step(input(1500.0, &[120.0, 1000.0, 220.0], true, false));
    assert!((v - (-2.2317887302030814)).abs() < 1e-12, "{v}");
    let v = r.step(input(1500.0, &[1000.0, 220.0, 400.0], false, false));
    assert!((v - (-0.22306742451946815)).abs() < 1e-12, "{v}");
    // Goal: 1000 / 100.
    assert_eq!(
        r.step(input(150.0, &[1000.0, 1000.0, 1000.0], false, true)),
        10.0
    );
    // Paper Fig. 6: 17·(atan(0.1·(d − 12)) − π/2) at d = 12 px is −17·π/2.
    assert!((r.proximity_term(120.0) + 17.0 * std::f64::consts::FRAC_PI_2).abs() < 1e-12);
}

#[test]
fn intruder_reward_matches_eq_14_deterministic_coefficients() {
    let r = &common::exp("moving_deterministic", &[]).scenario.reward;
    let v = r.step(input(1500.0, &[1000.0, 220.0, 400.0], false, false));
    assert!((v - (-0.3677471925622591)).abs() < 1e-12, "{v}");
}

#[test]
fn c1_zero_switches_the_arctan_term_off() {
    let r = &common::exp("moving_stochastic", &["reward.c_1=0"])
        .scenario
        .reward;
    let v = r.step(input(1500.0, &[120.0, 130.0, 140.0], false, false));
    assert!((v - (-1.2 / 100.0)).abs() < 1e-12, "{v}");
}

/// The smoothness penalty: −scale·(c_turn·|Δψ| + c_speed·|Δv|) on every step, the goal
/// state's included; off (bit for bit the paper's reward) at its default 0.
#[test]
fn the_smoothness_penalty_matches_hand_computed_values() {
    let plain = common::exp("moving_stochastic", &[])
        .scenario
        .reward
        .clone();
    let r = &common::exp(
        "moving_stochastic",
        &["reward.c_turn=0.05", "reward.c_speed=0.2"],
    )
    .scenario
    .reward;
    let ds = [1000.0, 220.0, 400.0];
    let step = |turn_deg: f64, speed_change_mps: f64, goal: bool| RewardInput {
        turn_deg,
        speed_change_mps,
        ..input(1500.0, &ds, false, goal)
    };
    // 12° and 3 m/s: (−0.22306742451946815·100 − 0.05·12 − 0.2·3) / 100.
    let v = r.step(step(12.0, 3.0, false));
    assert!((v - (-0.22306742451946815 - 0.012)).abs() < 1e-12, "{v}");
    // On the goal state: 1000 / 100 − (0.05·30) / 100.
    let v = r.step(step(30.0, 0.0, true));
    assert!((v - (10.0 - 0.015)).abs() < 1e-12, "{v}");
    // Without coefficients the change costs nothing, to the bit.
    assert_eq!(
        plain.step(step(30.0, 5.0, false)),
        plain.step(input(1500.0, &ds, false, false))
    );
    // A negative coefficient is refused, naming the field.
    let e = common::load_error("moving_stochastic", &["reward.c_turn=-1"]);
    assert!(e.contains("reward.c_turn"), "{e}");
}
