//! PPO-Lagrangian: the multiplier's update rule, the combined advantage, the schedule it
//! takes from `[algorithm.ppo]`, its training log and its checkpoints.

mod common;

use workbench::agents::Trainer as _;
use workbench::agents::ppo::PpoTrainer;
use workbench::agents::ppo::lagrangian::{LagrangianConfig, Multiplier, combine_advantages};

#[test]
fn the_multiplier_rises_above_the_limit_and_falls_to_zero_below_it() {
    let mut m = Multiplier::new(0.001);
    // Cost 0.5 against a limit of 0.02: λ rises, by Adam's ≈ lr per step.
    let mut last = m.lambda;
    for _ in 0..10 {
        m.update(0.5, 0.02, 0.035, None);
        assert!(m.lambda > last, "{} → {}", last, m.lambda);
        last = m.lambda;
    }
    assert!(
        (m.lambda - (0.001 + 10.0 * 0.035)).abs() < 0.01,
        "{}",
        m.lambda
    );
    // Cost 0 below the limit: λ falls (after Adam's momentum from the rise has turned),
    // reaches 0 and stays there.
    let mut steps = 0;
    while m.lambda > 0.0 {
        m.update(0.0, 0.02, 0.035, None);
        steps += 1;
        assert!(
            steps < 1000,
            "λ = {} after 1,000 steps below the limit",
            m.lambda
        );
    }
    eprintln!("λ reached 0 after {steps} iterations below the limit");
    for _ in 0..200 {
        m.update(0.0, 0.02, 0.035, None);
        assert_eq!(m.lambda, 0.0);
    }
    // From a fresh optimizer, a cost below the limit takes λ to 0 at once.
    let mut m = Multiplier::new(0.001);
    m.update(0.01, 0.02, 0.035, None);
    assert_eq!(m.lambda, 0.0);
    // The upper clamp holds.
    let mut m = Multiplier::new(0.0);
    for _ in 0..50 {
        m.update(1.0, 0.0, 0.1, Some(0.3));
    }
    assert_eq!(m.lambda, 0.3);
}

#[test]
fn the_combined_advantage_is_standardised_reward_minus_lambda_centred_cost() {
    let mut r = vec![1.0f32, 3.0, 5.0];
    let c = vec![0.0f32, 1.0, 2.0];
    combine_advantages(&mut r, &c, 0.5);
    // Â_r = (−1, 0, 1) (sample sd 2), Â_c = (−1, 0, 1): (Â_r − 0.5 Â_c) / 1.5.
    let want = [-1.0 / 3.0, 0.0, 1.0 / 3.0];
    for (x, w) in r.iter().zip(want) {
        assert!((*x as f64 - w).abs() < 1e-6, "{r:?}");
    }
    // λ = 0 leaves the standardised reward advantage.
    let mut r = vec![1.0f32, 3.0, 5.0];
    combine_advantages(&mut r, &c, 0.0);
    assert!((r[0] + 1.0).abs() < 1e-6 && (r[2] - 1.0).abs() < 1e-6);
}

#[test]
fn the_schedule_is_the_files_ppo_table_with_its_overrides() {
    let exp = common::exp(
        "moving_stochastic",
        &[
            "algorithm.kind=\"ppo_lagrangian\"",
            "algorithm.ppo_lagrangian.ent_coef=0.02",
            "algorithm.ppo_lagrangian.cost_limit=0.5",
        ],
    );
    let (ppo, lag) = exp.algorithm.ppo_schedule();
    let lag: LagrangianConfig = lag.expect("a Lagrangian schedule");
    assert_eq!(lag.cost_limit, 0.5);
    assert_eq!(ppo.ent_coef, 0.02);
    // The rest is moving_stochastic's [algorithm.ppo].
    assert_eq!((ppo.num_envs, ppo.num_steps), (32, 256));
}

#[test]
fn ppo_lagrangian_logs_cost_and_multiplier_and_resumes_bit_for_bit() {
    let exp = common::short_exp(
        "moving_stochastic",
        &[
            "algorithm.kind=\"ppo_lagrangian\"",
            "reward.conflict=0",
            "algorithm.ppo_lagrangian.cost_limit=0.5",
            "algorithm.ppo_lagrangian.lambda_lr=0.5",
        ],
    );
    let setup = exp.train_setup();
    let mut t = PpoTrainer::new(&setup, 2);
    let rows: Vec<_> = (0..4).map(|_| t.iterate().unwrap()).collect();
    for r in &rows {
        for col in ["episode_cost", "lagrange_multiplier", "cost_value_loss"] {
            assert!(r.columns().any(|(m, _)| m.name == col), "{col} logged");
        }
        assert!(r.get("cost_value_loss").is_finite() && r.get("cost_value_loss") >= 0.0);
        assert!(r.get("lagrange_multiplier") >= 0.0);
    }
    // Episodes of an untrained policy meet intruders: cost above 0.5 raises λ.
    let costs: Vec<f64> = rows.iter().map(|r| r.get("episode_cost")).collect();
    let lambdas: Vec<f64> = rows.iter().map(|r| r.get("lagrange_multiplier")).collect();
    eprintln!("episode cost {costs:?}, λ {lambdas:?}");
    let mut above = 0;
    for (w, c) in lambdas.windows(2).zip(&costs[1..]) {
        if c.is_finite() && *c > 0.5 {
            assert!(
                w[1] > w[0],
                "cost {c} above the limit, λ {} → {}",
                w[0],
                w[1]
            );
            above += 1;
        }
    }
    assert!(above > 0, "an iteration above the limit: {costs:?}");
    // Resume continues bit for bit, multiplier included.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("checkpoint.ckpt");
    let mut a = PpoTrainer::new(&setup, 2);
    a.iterate().unwrap();
    a.iterate().unwrap();
    a.save(&path).unwrap();
    let mut b = PpoTrainer::resume(&setup, &path).unwrap();
    let resumed: Vec<_> = (0..2)
        .map(|_| b.iterate().unwrap().without_wall_clock().bits())
        .collect();
    let whole: Vec<_> = rows[2..]
        .iter()
        .map(|r| r.clone().without_wall_clock().bits())
        .collect();
    assert_eq!(resumed, whole);
    // A PPO run does not resume as PPO-Lagrangian.
    let ppo = common::short_exp("moving_stochastic", &[]);
    let err = PpoTrainer::resume(&ppo.train_setup(), &path)
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("multiplier") || err.contains("ppo_lagrangian"),
        "{err}"
    );
}
