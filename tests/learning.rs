//! Slow test (its name starts with `slow_`; `cargo test --release -- --skip slow_` leaves it
//! out). PPO must learn: a 1 M-step run on `static_circle` (≈ 70 s here, the experiment's own
//! schedule, fixed seed) clearly beats the `straight` baseline on the paper's 160-start
//! protocol. Measured: seed 1 reaches 139 / 160 (straight: 106 / 160).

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
