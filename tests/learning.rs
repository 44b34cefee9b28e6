//! Slow tests (their names start with `slow_`; `cargo test --release -- --skip slow_` leaves
//! them out): each algorithm learns `static_circle` within a short budget, fixed seed, and
//! clearly beats the `straight` baseline (106 / 160) on the paper's 160-start protocol.
//! PPO: a 1 M-step run (≈ 70 s here, the experiment's own schedule) reaches 139 / 160.

mod common;

use workbench::agents::Straight;
use workbench::agents::Trainer as _;
use workbench::agents::ppo::PpoTrainer as Trainer;
use workbench::protocol::evaluate;

#[test]
fn slow_ppo_beats_straight_on_static_circle() {
    let exp = common::exp("static_circle", &["ppo.total_timesteps=1000000"]);
    let mut trainer = Trainer::new(&exp.train_setup(), 1);
    let mut log = Vec::new();
    while !trainer.done() {
        log.push(trainer.iterate().unwrap());
    }
    let (ppo, _) = evaluate(&exp, &mut trainer.policy());
    let (straight, _) = evaluate(&exp, &mut Straight);
    eprintln!(
        "ppo {} / 160 after 1 M steps, straight {} / 160",
        ppo.successes, straight.successes
    );
    assert_eq!(straight.successes, 106);
    assert!(
        ppo.successes >= 130 && ppo.successes >= straight.successes + 20,
        "ppo {} / 160 vs straight {} / 160",
        ppo.successes,
        straight.successes
    );
    // The training log went up: late success rate above the early one.
    let early = log[5].core.success_rate;
    let late = log.last().unwrap().core.success_rate;
    assert!(late > early, "training success {early} → {late}");
}

/// SAC must learn too: 100,000 steps on `static_circle` (4 environments, 2×64 ReLU
/// networks, batch 128; ≈ 15 s here) clearly beat `straight` on the paper's protocol.
/// Measured: seed 1 reaches 127 / 160.
#[test]
fn slow_sac_beats_straight_on_static_circle() {
    let exp = common::exp(
        "static_circle",
        &[
            "algorithm.kind=\"sac\"",
            "network.hidden=[64, 64]",
            "algorithm.sac.num_envs=4",
            "algorithm.sac.batch_size=128",
            "run.total_timesteps=100000",
        ],
    );
    let mut trainer = workbench::agents::new_trainer(&exp.train_setup(), 1).unwrap();
    let mut log = Vec::new();
    while !trainer.done() {
        log.push(trainer.iterate().unwrap());
    }
    let (sac, _) = evaluate(&exp, &mut trainer.policy());
    eprintln!("sac {} / 160 after 100,000 steps", sac.successes);
    assert!(sac.successes >= 120, "sac {} / 160", sac.successes);
    let early = log[1].core.success_rate;
    let late = log.last().unwrap().core.success_rate;
    assert!(late > early + 0.3, "training success {early} → {late}");
}

/// PPO-Lagrangian learns with the conflict cost instead of the reward's penalty
/// (`reward.conflict = 0`): 1 M steps on `static_circle` (≈ 25 s here, the file's PPO
/// schedule) beat `straight` and bring the training crash rate down while λ rises (the cost
/// stays above the 0.02 limit all along). Measured: seed 1 reaches 113 / 160 (PPO with the
/// penalty: 139); the episode cost (the training crash rate) falls from 0.35 over the first
/// ten iterations to 0.30 over the last ten; λ ends at 3.8.
#[test]
fn slow_ppo_lagrangian_learns_static_circle_with_a_cost_limit() {
    let exp = common::exp(
        "static_circle",
        &[
            "algorithm.kind=\"ppo_lagrangian\"",
            "reward.conflict=0",
            "run.total_timesteps=1000000",
        ],
    );
    let mut trainer = workbench::agents::new_trainer(&exp.train_setup(), 1).unwrap();
    let mut log = Vec::new();
    while !trainer.done() {
        log.push(trainer.iterate().unwrap());
    }
    let (lag, _) = evaluate(&exp, &mut trainer.policy());
    eprintln!("ppo_lagrangian {} / 160 after 1 M steps", lag.successes);
    assert!(
        lag.successes >= 110,
        "ppo_lagrangian {} / 160",
        lag.successes
    );
    // Mean over the rows that have a value (an iteration without a finished episode has none).
    let mean = |rows: &[workbench::agents::log::LogRow], col: &str| {
        let v: Vec<f64> = rows
            .iter()
            .map(|r| r.get(col))
            .filter(|v| v.is_finite())
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let (early, late) = (&log[..10], &log[log.len() - 10..]);
    assert!(
        mean(late, "success_rate") > mean(early, "success_rate") + 0.1,
        "training success"
    );
    assert!(
        mean(late, "episode_cost") < mean(early, "episode_cost") - 0.02,
        "episode cost {} → {}",
        mean(early, "episode_cost"),
        mean(late, "episode_cost")
    );
    assert!(log.last().unwrap().get("lagrange_multiplier") > 1.0);
}
