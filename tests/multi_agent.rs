//! Several learning aircraft: shared-policy PPO and MAPPO learn the two-aircraft swap, a
//! multi-agent evaluation writes its all-agents metrics, and what a multi-agent scenario
//! cannot do is refused before any work.

mod common;

use workbench::protocol::evaluate;

/// Shared-policy PPO on `multi_swap_2` (two aircraft head-on, each to the other's start):
/// 300,000 agent-steps (≈ 5 s here, the file's schedule: 16 episodes × 2 rows × 256 steps)
/// from seed 1. Measured: 200 / 200 episodes with both aircraft at their goals without a
/// conflict; `straight` flies all but 1 into a conflict (the jitter of ±100 m sometimes
/// sets the two more than 150 m apart sideways).
#[test]
fn shared_ppo_learns_the_two_aircraft_swap() {
    let exp = common::exp("multi_swap_2", &["run.total_timesteps=300000"]);
    let mut trainer = workbench::agents::new_trainer(&exp.train_setup(), 1).unwrap();
    while !trainer.done() {
        trainer.iterate().unwrap();
    }
    let (ppo, _) = evaluate(&exp, &mut trainer.policy());
    let (straight, _) = evaluate(&exp, &mut workbench::agents::Straight);
    let all = |s: &workbench::protocol::Summary| s.multi.as_ref().unwrap().all_agents_successes;
    eprintln!(
        "ppo {} / 200 all-agents successes after 300,000 agent-steps, straight {}",
        all(&ppo),
        all(&straight)
    );
    assert!(all(&straight) <= 5, "straight {} / 200", all(&straight));
    assert!(all(&ppo) >= 180, "ppo {} / 200", all(&ppo));
    // Two agent rows per episode, each counted.
    assert_eq!(ppo.episodes, 400);
    assert_eq!(ppo.multi.as_ref().unwrap().agent_successes.len(), 2);
}

/// MAPPO (the shared policy with a centralised critic on the agent-specific global state)
/// on the same swap and budget, from seed 1 (≈ 3 s here). Measured: 200 / 200. Its
/// checkpoint's critic reads the observation then the global state, and the checkpoint
/// flies as a PPO policy does (the actor alone) — the same as the trainer's own policy.
#[test]
fn mappo_learns_the_two_aircraft_swap() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = common::workbench(&[
        "-q",
        "run",
        "multi_swap_2",
        "--seed",
        "1",
        "--set",
        "algorithm.kind=\"mappo\"",
        "--steps",
        "300000",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("eval_summary.json")).unwrap())
            .unwrap();
    let all = summary["multi"]["all_agents_successes"].as_u64().unwrap();
    eprintln!("mappo {all} / 200 all-agents successes after 300,000 agent-steps");
    assert!(all >= 180, "mappo {all} / 200");
    // The checkpoint: MAPPO's, its critic the observation and 14 values wider (two aircraft
    // × 7, no intruders).
    let exp = common::exp("multi_swap_2", &["algorithm.kind=\"mappo\""]);
    let ckpt = out.join("checkpoint.ckpt");
    let ck = workbench::agents::ppo::checkpoint::load(
        &ckpt,
        &exp.scenario,
        &burn::prelude::Device::flex(),
    )
    .unwrap();
    let d = exp.scenario.observation_dim();
    assert_eq!(ck.state.algorithm, "mappo");
    assert_eq!(ck.state.critic_dim, Some(d + 14));
    assert_eq!(ck.model.critic.d_in(), d + 14);
    assert_eq!(ck.model.actor.d_in(), d);
    let (mut policy, header, _) = workbench::agents::load_policy(&ckpt, &exp.scenario).unwrap();
    assert_eq!(header.algorithm, "mappo");
    let (again, _) = evaluate(&exp, policy.as_mut());
    assert_eq!(
        again.multi.as_ref().unwrap().all_agents_successes as u64,
        all
    );
    // The global critic input is narrower; a checkpoint of the other is refused on resume.
    let global = common::exp(
        "multi_swap_2",
        &[
            "algorithm.kind=\"mappo\"",
            "algorithm.mappo.critic_input=\"global\"",
        ],
    );
    let err = workbench::agents::resume_trainer(&global.train_setup(), &ckpt)
        .err()
        .expect("a critic of another width is refused");
    assert!(err.to_string().contains("critic reads"), "{err}");
    // And a PPO experiment does not resume MAPPO's run.
    let ppo = common::exp("multi_swap_2", &[]);
    let err = workbench::agents::resume_trainer(&ppo.train_setup(), &ckpt)
        .err()
        .expect("another algorithm's checkpoint is refused");
    assert!(err.to_string().contains("mappo"), "{err}");
}

/// A MAPPO run of another scenario resumes from its checkpoint, counts kept (the bit-for-bit
/// comparison is `a_multi_agent_run_resumes_bit_for_bit`).
#[test]
fn a_mappo_run_resumes() {
    let exp = common::exp(
        "multi_crossing_4",
        &[
            "algorithm.kind=\"mappo\"",
            "algorithm.mappo.num_steps=32",
            "algorithm.mappo.num_minibatches=4",
        ],
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("checkpoint.ckpt");
    let mut t = workbench::agents::new_trainer(&exp.train_setup(), 2).unwrap();
    t.iterate().unwrap();
    let step = t.global_step();
    t.save(&path).unwrap();
    let mut r = workbench::agents::resume_trainer(&exp.train_setup(), &path).unwrap();
    assert_eq!((r.global_step(), r.iteration()), (step, 1));
    let row = r.iterate().unwrap();
    assert!(row.step > step && r.iteration() == 2);
}

#[test]
fn a_multi_agent_eval_writes_all_agents_metrics() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("eval");
    let o = common::workbench(&[
        "-q",
        "eval",
        "multi_crossing_4",
        "--policy",
        "orca",
        "--set",
        "evaluation.protocol.episodes=20",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let text = std::fs::read_to_string(out.join("eval_summary.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let m = &v["multi"];
    assert_eq!(m["episodes"], 20);
    assert_eq!(m["agents"], 4);
    let per_agent: Vec<u64> = m["agent_successes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap())
        .collect();
    assert_eq!(per_agent.len(), 4);
    // The summary's successes are the agents': their sum.
    assert_eq!(
        v["successes"].as_u64().unwrap(),
        per_agent.iter().sum::<u64>()
    );
    let all = m["all_agents_successes"].as_u64().unwrap();
    assert!(all <= *per_agent.iter().min().unwrap());
    // Six pairs, one closest approach each per episode; each row names its agent.
    assert_eq!(m["pairs"].as_array().unwrap().len(), 6);
    assert_eq!(
        m["pairs"][0]["min_separation_m"].as_array().unwrap().len(),
        20
    );
    assert_eq!(v["per_episode"].as_array().unwrap().len(), 80);
    assert_eq!(v["per_episode"][3]["agent"], 3);
}

#[test]
fn what_a_multi_agent_scenario_cannot_do_is_refused() {
    for (set, field) in [
        ("algorithm.kind=\"sac\"", "algorithm.kind"),
        ("algorithm.ppo.num_envs=33", "algorithm.ppo.num_envs"),
        ("algorithm.mappo.num_envs=33", "algorithm.mappo.num_envs"),
        (
            "algorithm.mappo.critic_input=\"everything\"",
            "algorithm.mappo.critic_input",
        ),
        ("algorithm.mappo.num_stepz=3", "algorithm.mappo.num_stepz"),
        (
            "safety.conflict_terminates=true",
            "safety.conflict_terminates",
        ),
        ("multi.jitter_m=300", "aircraft[0].start"),
        ("multi.conflict_ends=\"sometimes\"", "multi.conflict_ends"),
    ] {
        let o = common::workbench(&[
            "-q",
            "eval",
            "multi_crossing_4",
            "--policy",
            "straight",
            "--set",
            set,
        ]);
        assert!(!o.status.success(), "{set} accepted");
        let e = common::stderr(&o);
        assert!(e.contains(field), "{set}: {e}");
    }
}

#[test]
fn mappo_is_refused_for_a_single_ownship() {
    let o = common::workbench(&[
        "-q",
        "run",
        "moving_stochastic",
        "--set",
        "algorithm.kind=\"mappo\"",
        "--steps",
        "1000",
    ]);
    assert!(!o.status.success());
    let e = common::stderr(&o);
    assert!(
        e.contains("algorithm.kind") && e.contains("multi-agent"),
        "{e}"
    );
}

#[test]
fn the_assessment_refuses_a_multi_agent_scenario() {
    let o = common::workbench(&["-q", "assess", "multi_crossing_4", "--encounters", "10"]);
    assert!(!o.status.success());
    assert!(
        common::stderr(&o).contains("[[aircraft]]"),
        "{}",
        common::stderr(&o)
    );
}

/// A multi-agent run resumed from its checkpoint goes on bit for bit as an uninterrupted one:
/// model, optimiser, normalisers, counters and every episode in flight (each aircraft, the
/// scripted intruders, the rows that have left) — for shared PPO and for MAPPO.
#[test]
fn a_multi_agent_run_resumes_bit_for_bit() {
    use workbench::agents::log::to_csv;
    for (name, set) in [
        ("multi_swap_2", vec!["algorithm.ppo.num_steps=64"]),
        (
            "multi_moving_mixed",
            vec![
                "algorithm.kind=\"mappo\"",
                "algorithm.mappo.num_steps=48",
                "algorithm.mappo.num_minibatches=4",
            ],
        ),
    ] {
        let exp = common::exp(name, &set);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("checkpoint.ckpt");
        let mut straight = workbench::agents::new_trainer(&exp.train_setup(), 4).unwrap();
        let all: Vec<_> = (0..4)
            .map(|_| straight.iterate().unwrap().without_wall_clock())
            .collect();
        let mut t = workbench::agents::new_trainer(&exp.train_setup(), 4).unwrap();
        let mut rows: Vec<_> = (0..2)
            .map(|_| t.iterate().unwrap().without_wall_clock())
            .collect();
        let step = t.global_step();
        // Decisions, not slots: fewer than rows × steps where aircraft had left.
        assert!(step > 0, "{name}: {step}");
        t.save(&path).unwrap();
        drop(t);
        let mut r = workbench::agents::resume_trainer(&exp.train_setup(), &path).unwrap();
        assert_eq!((r.global_step(), r.iteration()), (step, 2), "{name}");
        rows.extend((0..2).map(|_| r.iterate().unwrap().without_wall_clock()));
        assert_eq!(
            to_csv(&rows),
            to_csv(&all),
            "{name}: resumed ≠ uninterrupted"
        );
        // And its policy is the uninterrupted run's.
        let (a, _) = evaluate(&exp, &mut straight.policy());
        let (b, _) = evaluate(&exp, &mut r.policy());
        assert_eq!(a.successes, b.successes, "{name}");
    }
}
