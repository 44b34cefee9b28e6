//! PPO training runs: determinism, checkpoints (round trip, corruption, resume bit for bit),
//! the training log, and network shapes other than the paper's.

mod common;

use workbench::agents::Policy;
use workbench::agents::Trainer as _;
use workbench::agents::log::to_csv;
use workbench::agents::ppo::{PpoPolicy, PpoTrainer as Trainer};
use workbench::sim::{Env, UasEnv};

#[test]
fn same_seed_gives_the_same_training_log() {
    let exp = common::short_exp("moving_stochastic", &[]);
    let run = || {
        let mut t = Trainer::new(&exp.train_setup(), 7);
        // Wall-clock columns differ between runs; everything else must not.
        (0..3)
            .map(|_| t.iterate().unwrap().without_wall_clock().bits())
            .collect::<Vec<_>>()
    };
    let a = run();
    assert_eq!(a, run());
    // The new columns are filled.
    let mut t = Trainer::new(&exp.train_setup(), 7);
    let row = t.iterate().unwrap();
    assert!(
        row.get("grad_norm") > 0.0 && row.get("grad_norm").is_finite(),
        "{row:?}"
    );
    assert!(
        (row.get("action_std") - 1.0).abs() < 0.05,
        "log-std starts at 0: {row:?}"
    );
}

#[test]
fn checkpoint_round_trip_gives_identical_actions_and_resume_continues() {
    let exp = common::short_exp("static_circle", &[]);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("checkpoint.ckpt");
    let mut t = Trainer::new(&exp.train_setup(), 5);
    t.iterate().unwrap();
    t.iterate().unwrap();
    t.save(&path).unwrap();
    let batch = common::SHORT_BATCH;
    assert_eq!(t.global_step(), 2 * batch);

    let mut live = t.policy();
    let mut loaded = PpoPolicy::load(&path, &exp.scenario).unwrap();
    let mut env = UasEnv::new(exp.scenario.clone(), 0);
    let mut obs = vec![0.0; env.observation_dim()];
    env.reset(Some(3), &mut obs);
    for _ in 0..50 {
        let (mut a, mut b) = ([0.0f32], [0.0f32]);
        live.act(&env, &obs, &mut a);
        loaded.act(&env, &obs, &mut b);
        assert_eq!(a[0].to_bits(), b[0].to_bits());
        if env.step(&a, &mut obs).done() {
            env.reset(None, &mut obs);
        }
    }

    // Resumed, it continues the step and iteration counts.
    let mut r = Trainer::resume(&exp.train_setup(), &path).unwrap();
    assert_eq!((r.global_step(), r.iteration()), (2 * batch, 2));
    let row = r.iterate().unwrap();
    assert_eq!((row.step, r.global_step()), (3 * batch, 3 * batch));
}

#[test]
fn a_resumed_training_continues_bit_for_bit() {
    // Episodes run across iteration boundaries: the checkpoint carries the environments
    // mid-episode, the generators, the normalisers and Adam, so a resumed run logs what an
    // uninterrupted one does (three resumes in a row here).
    for name in [
        "static_circle",
        "moving_stochastic",
        "static_circle_noisy_position",
    ] {
        let exp = common::short_exp(name, &[]);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("checkpoint.ckpt");
        let mut whole = Trainer::new(&exp.train_setup(), 9);
        let straight: Vec<_> = (0..6)
            .map(|_| whole.iterate().unwrap().without_wall_clock())
            .collect();
        let mut t = Trainer::new(&exp.train_setup(), 9);
        let mut resumed = Vec::new();
        for _ in 0..3 {
            resumed.extend((0..2).map(|_| t.iterate().unwrap().without_wall_clock()));
            t.save(&path).unwrap();
            t = Trainer::resume(&exp.train_setup(), &path).unwrap();
        }
        assert_eq!(to_csv(&resumed), to_csv(&straight), "{name}");
        // And the resumed trainer's next iteration is the uninterrupted one's.
        assert_eq!(
            to_csv(&[t.iterate().unwrap().without_wall_clock()]),
            to_csv(&[whole.iterate().unwrap().without_wall_clock()]),
            "{name}"
        );
    }
}

#[test]
fn corrupt_and_mismatched_checkpoints_are_errors() {
    let exp = common::short_exp("static_circle", &[]);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.ckpt");
    let mut t = Trainer::new(&exp.train_setup(), 5);
    t.iterate().unwrap();
    t.save(&path).unwrap();
    // Another experiment with other shapes.
    let other = common::short_exp("moving_stochastic", &[]);
    let e = PpoPolicy::load(&path, &other.scenario)
        .unwrap_err()
        .to_string();
    assert!(e.contains("trained on experiment `static_circle`"), "{e}");
    // Another experiment of the same layout takes it.
    let same_layout = common::short_exp("static_rect", &[]);
    assert!(PpoPolicy::load(&path, &same_layout.scenario).is_ok());
    // Truncated and garbled files.
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let e = PpoPolicy::load(&path, &exp.scenario)
        .unwrap_err()
        .to_string();
    assert!(e.contains("checksum mismatch"), "{e}");
    std::fs::write(&path, b"hello world, not a checkpoint").unwrap();
    let e = PpoPolicy::load(&path, &exp.scenario)
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad magic"), "{e}");
    // One flipped bit anywhere — header, state, weights (a sign bit), optimizer, checksum —
    // is reported as corruption, never loaded.
    for at in (8..bytes.len()).step_by(bytes.len() / 61) {
        for bit in [0x01u8, 0x80] {
            let mut garbled = bytes.clone();
            garbled[at] ^= bit;
            std::fs::write(&path, &garbled).unwrap();
            let e = PpoPolicy::load(&path, &exp.scenario)
                .unwrap_err()
                .to_string();
            assert!(e.contains("checksum mismatch"), "byte {at}: {e}");
        }
    }
    // A format-2 file (no checksum, older magic) still loads.
    let body = &bytes[8..bytes.len() - 4];
    let json_len = u64::from_le_bytes(body[..8].try_into().unwrap()) as usize;
    let json = std::str::from_utf8(&body[8..8 + json_len]).unwrap();
    let current = format!(
        "\"format_version\":{}",
        workbench::agents::ppo::checkpoint::FORMAT_VERSION
    );
    assert!(json.contains(&current), "{json}");
    let json = json.replace(&current, "\"format_version\":2");
    let mut legacy = b"UASWBCK1".to_vec();
    legacy.extend_from_slice(&(json.len() as u64).to_le_bytes());
    legacy.extend_from_slice(json.as_bytes());
    legacy.extend_from_slice(&body[8 + json_len..]);
    std::fs::write(&path, &legacy).unwrap();
    PpoPolicy::load(&path, &exp.scenario).expect("format 2 loads");
    // …but a current state behind the old magic (a checksum stripped off) does not.
    let mut stripped = b"UASWBCK1".to_vec();
    stripped.extend_from_slice(body);
    std::fs::write(&path, &stripped).unwrap();
    let e = PpoPolicy::load(&path, &exp.scenario)
        .unwrap_err()
        .to_string();
    assert!(e.contains("does not match the file's header"), "{e}");
}

#[test]
fn a_training_log_lacking_newer_columns_still_reads_by_name() {
    use workbench::agents::log::{CORE, CoreMetrics, LogRow, from_csv, to_csv};
    use workbench::agents::ppo::log::{METRICS, PpoMetrics};
    // The header of logs written before `grad_norm`, `action_std` and `conflict_steps`
    // existed, one row before the first finished episode (empty cells) and one after.
    let old = "step,wall_time_s,episode_return_mean,episode_length_mean,success_rate,policy_loss,value_loss,entropy,approx_kl,clip_fraction,explained_variance,learning_rate,steps_per_second\n\
               2048,1.5,,,,0.01,0.2,1.42,0.003,0.05,0.1,0.0003,15000\n\
               4096,3,-12.5,210,0.25,0.02,0.3,1.4,0.004,0.06,0.2,0.00029,16000\n";
    let rows = from_csv(old).unwrap();
    assert_eq!(rows.len(), 2);
    assert_eq!((rows[0].step, rows[1].step), (2048, 4096));
    assert!(rows[0].core.episode_return_mean.is_nan() && rows[0].core.success_rate.is_nan());
    assert_eq!(rows[1].core.episode_return_mean, -12.5);
    assert_eq!(rows[1].get("entropy"), 1.4);
    assert_eq!(rows[1].core.steps_per_second, 16000.0);
    assert!(
        rows[1].get("grad_norm").is_nan()
            && rows[1].get("action_std").is_nan()
            && rows[1].core.conflict_steps.is_nan(),
        "absent, not an error"
    );
    // Columns in another order, and a column this build does not know, read by name.
    let shuffled = "entropy,step,some_future_metric\n1.25,512,7\n";
    let r = from_csv(shuffled).unwrap();
    assert_eq!((r[0].step, r[0].get("entropy")), (512, 1.25));
    assert!(r[0].get("policy_loss").is_nan());
    // A log without its key column, or with a malformed value, is an error naming it.
    assert!(from_csv("entropy\n1.0\n").unwrap_err().contains("step"));
    let e = from_csv("step,entropy\n512,abc\n").unwrap_err();
    assert!(e.contains("entropy") && e.contains("row 1"), "{e}");
    // A full row round-trips through the CSV (values as f32 text) and through JSON.
    let own = PpoMetrics {
        grad_norm: 0.375,
        action_std: 0.5,
        ..PpoMetrics::default()
    };
    let core = CoreMetrics {
        conflict_steps: 12.0,
        ..CoreMetrics::default()
    };
    let full = LogRow::new(8192, core, METRICS, own.values());
    let back = from_csv(&to_csv(std::slice::from_ref(&full))).unwrap();
    assert_eq!(back[0].bits(), full.bits());
    let json: LogRow = serde_json::from_str(&serde_json::to_string(&full).unwrap()).unwrap();
    assert_eq!(json.bits(), full.bits());
    // The header is `step`, the core metrics, then PPO's, each once.
    let header = to_csv(&[full]).lines().next().unwrap().to_string();
    let names: Vec<&str> = std::iter::once("step")
        .chain(CORE.iter().map(|m| m.name))
        .chain(METRICS.iter().map(|m| m.name))
        .collect();
    assert_eq!(header, names.join(","));
    // The shipped logs read, every column they were written with present.
    let shipped = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("experiments/trained/static_circle/seed1/train_log.csv"),
    )
    .unwrap();
    let rows = from_csv(&shipped).unwrap();
    assert!(rows.len() > 100 && rows.iter().all(|r| r.get("grad_norm").is_finite()));
    assert!(rows.last().unwrap().core.success_rate > 0.5);
}

#[test]
fn training_counts_the_conflict_steps_it_meets() {
    // Intruders at the start box: conflicts from the first steps, counted in every
    // environment, never decreasing, and the same count again on a resume.
    let exp = common::short_exp("moving_stochastic", &["spawn.min_intruder_distance_m=0"]);
    let mut t = Trainer::new(&exp.train_setup(), 3);
    let rows: Vec<f64> = (0..3)
        .map(|_| t.iterate().unwrap().core.conflict_steps)
        .collect();
    assert!(
        rows[0] >= 0.0 && rows.windows(2).all(|w| w[1] >= w[0]),
        "{rows:?}"
    );
    assert!(rows[2] > 0.0, "{rows:?}");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.ckpt");
    t.save(&path).unwrap();
    let mut r = Trainer::resume(&exp.train_setup(), &path).unwrap();
    let next = t.iterate().unwrap().core.conflict_steps;
    assert_eq!(r.iterate().unwrap().core.conflict_steps, next);
}

#[test]
fn a_kill_between_the_checkpoint_and_best_ckpt_is_repaired_on_resume() {
    use workbench::app::eval_log::EvalRow;
    use workbench::app::run_dir::RunDir;
    use workbench::app::train::{History, reconcile_best};
    let exp = common::short_exp("static_circle", &[]);
    let dir = tempfile::tempdir().unwrap();
    let run = RunDir::at(dir.path());
    let mut t = Trainer::new(&exp.train_setup(), 4);
    t.iterate().unwrap();
    t.save(&run.best_checkpoint()).unwrap(); // the best so far, one iteration in
    t.iterate().unwrap();
    t.save(&run.checkpoint()).unwrap(); // a new best was checkpointed, then the kill
    let row = |step: u64, successes: usize| EvalRow {
        step,
        wall_time_s: 0.0,
        episodes: 10,
        successes,
        success_rate: successes as f64 / 10.0,
        conflict_episodes: 0,
        min_separation_p5_m: Some(50.0),
        path_ratio: Some(1.1),
        mean_return: 0.0,
        test_successes: None,
        test_episodes: None,
        test_time_s: None,
    };
    let b = common::SHORT_BATCH;
    let history = History {
        log: Vec::new(),
        evals: vec![row(b, 5), row(2 * b, 7)],
    };
    reconcile_best(&run, &history).unwrap();
    assert_eq!(
        std::fs::read(run.best_checkpoint()).unwrap(),
        std::fs::read(run.checkpoint()).unwrap(),
        "best.ckpt now holds the best row's policy"
    );
    // When the checkpoint is not at the best row's step there is nothing to repair from:
    // best.ckpt is left as it is.
    let history = History {
        log: Vec::new(),
        evals: vec![row(b, 9), row(2 * b, 7)],
    };
    t.save(&run.checkpoint()).unwrap();
    let before = std::fs::read(run.best_checkpoint()).unwrap();
    reconcile_best(&run, &history).unwrap();
    assert_eq!(std::fs::read(run.best_checkpoint()).unwrap(), before);
}

#[test]
fn other_network_shapes_train_through_autodiff_deterministically_and_resume() {
    for set in [
        &["network.hidden=[32, 32, 32]"][..],
        &["network.activation=\"relu\""],
        &["network.actor.hidden=[16]", "network.critic.hidden=[24, 8]"],
    ] {
        let exp = common::short_exp("static_circle", set);
        let run = |iterations: usize| {
            let mut t = Trainer::new(&exp.train_setup(), 5);
            (0..iterations)
                .map(|_| t.iterate().unwrap().without_wall_clock().bits())
                .collect::<Vec<_>>()
        };
        let a = run(2);
        assert_eq!(a, run(2), "{set:?}: the same bits twice on one machine");
        // A checkpoint carries the shapes; resuming continues the same run.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.ckpt");
        let mut t = Trainer::new(&exp.train_setup(), 5);
        t.iterate().unwrap();
        t.save(&path).unwrap();
        let mut r = Trainer::resume(&exp.train_setup(), &path).unwrap();
        assert_eq!(
            r.iterate().unwrap().without_wall_clock().bits(),
            a[1],
            "{set:?}: resumed"
        );
        let p = PpoPolicy::load(&path, &exp.scenario).unwrap();
        assert_eq!(p.name(), format!("ppo ({})", path.display()));
        // Another experiment's shapes refuse it as a resume.
        let other = common::short_exp("static_circle", &[]);
        let e = Trainer::resume(&other.train_setup(), &path)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("differ from the experiment's [network]"), "{e}");
    }
}

#[test]
fn a_sorting_policy_sorts_its_slots_everywhere_and_its_checkpoint_says_so() {
    for (word, seed) in [("nearest_first", 3), ("most_urgent_first", 5)] {
        sorting_policy(word, seed);
    }
    // The two sorts are two policies: one does not resume as the other.
    let urgent = common::short_exp(
        "moving_stochastic",
        &["ppo.intruder_slots=\"most_urgent_first\""],
    );
    let nearest = common::short_exp(
        "moving_stochastic",
        &["ppo.intruder_slots=\"nearest_first\""],
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("u.ckpt");
    let (t, _) = one_iteration_each(&urgent, &nearest, 6, &path);
    let e = resumes_and_refuses_the_other_setting(t, &urgent, &nearest, &path);
    assert!(e.contains("algorithm.ppo.intruder_slots"), "{e}");
}

/// A short policy sorting its intruder slots by `word`: the same action on every listed
/// order, its stage kept through save, load and resume, refused by other slot layouts.
fn sorting_policy(word: &str, seed: u64) {
    let set = format!("ppo.intruder_slots=\"{word}\"");
    let sorted = [set.as_str()];
    let exp = common::short_exp("moving_stochastic", &sorted);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.ckpt");
    // It trains on other bits than the policy that reads the slots as observed.
    let plain = common::short_exp("moving_stochastic", &[]);
    let (t, u) = one_iteration_each(&exp, &plain, seed, &path);

    // The loaded policy acts the same on every order of the same three intruders (the
    // observation's slots: 7 values after s0's 5), and the slots' order does matter to a
    // policy that reads them as observed.
    let mut p = PpoPolicy::load(&path, &exp.scenario).unwrap();
    let mut q = u.policy();
    let mut env = UasEnv::new(exp.scenario.clone(), 0);
    let mut obs = vec![0.0; env.observation_dim()];
    assert_eq!(obs.len(), 5 + 3 * 7);
    env.reset(Some(11), &mut obs);
    let mut plain_differs = false;
    for _ in 0..40 {
        let act = |p: &mut dyn Policy, o: &[f32]| {
            let mut a = [0.0f32];
            p.act(&env, o, &mut a);
            a[0].to_bits()
        };
        let a = act(&mut p, &obs);
        for order in [[0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]] {
            let mut o = obs[..5].to_vec();
            for i in order {
                o.extend_from_slice(&obs[5 + 7 * i..5 + 7 * (i + 1)]);
            }
            assert_eq!(act(&mut p, &o), a, "{word}: order {order:?}");
            plain_differs |= act(&mut q, &o) != act(&mut q, &obs);
        }
        let mut action = [0.0f32];
        p.act(&env, &obs, &mut action);
        if env.step(&action, &mut obs).done() {
            env.reset(None, &mut obs);
        }
    }
    assert!(
        plain_differs,
        "the observed-order policy reads another order alike"
    );

    let e = resumes_and_refuses_the_other_setting(t, &exp, &plain, &path);
    assert!(e.contains("algorithm.ppo.intruder_slots"), "{e}");
    // An experiment with other intruder slots refuses it on load.
    let five = common::short_exp("moving_stochastic", &["observation.nearest_intruders=5"]);
    assert!(PpoPolicy::load(&path, &five.scenario).is_err());
    // …and so does one of the same width whose slots lie elsewhere: s0 of 3, eight
    // (empty) obstacle slots, one intruder slot — 26 values, its slot at 19, not 5.
    let moved = common::short_exp(
        "moving_stochastic",
        &[
            "observation.goal_vector=false",
            "observation.nearest_obstacles=8",
            "observation.nearest_intruders=1",
        ],
    );
    assert_eq!(
        moved.scenario.observation_dim(),
        exp.scenario.observation_dim()
    );
    let e = PpoPolicy::load(&path, &moved.scenario)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("algorithm.ppo.intruder_slots stage") && e.contains("lays them out"),
        "{e}"
    );
}

/// `exp` trained one iteration from `seed` and saved at `path`, and `other` trained one
/// iteration from the same seed, which must give other bits: the two trainers.
fn one_iteration_each(
    exp: &workbench::experiment::Experiment,
    other: &workbench::experiment::Experiment,
    seed: u64,
    path: &std::path::Path,
) -> (Trainer, Trainer) {
    let mut t = Trainer::new(&exp.train_setup(), seed);
    let first = t.iterate().unwrap().without_wall_clock().bits();
    t.save(path).unwrap();
    let mut u = Trainer::new(&other.train_setup(), seed);
    assert_ne!(
        u.iterate().unwrap().without_wall_clock().bits(),
        first,
        "the other setting trained the same bits"
    );
    (t, u)
}

/// A resume of the checkpoint at `path` — `trained`'s on `exp`, saved by
/// [`one_iteration_each`] — continues as `trained` itself does, bit for bit; the error text
/// of resuming it under `other`.
fn resumes_and_refuses_the_other_setting(
    mut trained: Trainer,
    exp: &workbench::experiment::Experiment,
    other: &workbench::experiment::Experiment,
    path: &std::path::Path,
) -> String {
    let next = trained.iterate().unwrap().without_wall_clock().bits();
    let mut r = Trainer::resume(&exp.train_setup(), path).unwrap();
    assert_eq!(r.iterate().unwrap().without_wall_clock().bits(), next);
    Trainer::resume(&other.train_setup(), path)
        .err()
        .unwrap()
        .to_string()
}

#[test]
fn a_closest_approach_policy_keeps_its_stage_through_checkpoints_and_resumes() {
    let cpa = ["ppo.intruder_features=\"closest_approach\""];
    let exp = common::short_exp("moving_stochastic", &cpa);
    let plain = common::short_exp("moving_stochastic", &[]);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.ckpt");
    let (t, u) = one_iteration_each(&exp, &plain, 4, &path);
    // The loaded policy acts as the live one, and reads the closest approach rather than
    // Vref: two observations that differ in Vref alone (the ownship's velocity relative to
    // an intruder whose position stays) give the same action when their closest
    // approaches agree — here both diverging, so the closest approach is now, at the
    // present distance.
    let mut live = t.policy();
    let mut p = PpoPolicy::load(&path, &exp.scenario).unwrap();
    let mut env = UasEnv::new(exp.scenario.clone(), 0);
    let mut obs = vec![0.0; env.observation_dim()];
    env.reset(Some(5), &mut obs);
    for _ in 0..30 {
        let (mut a, mut b) = ([0.0f32], [0.0f32]);
        live.act(&env, &obs, &mut a);
        p.act(&env, &obs, &mut b);
        assert_eq!(a[0].to_bits(), b[0].to_bits());
        if env.step(&a, &mut obs).done() {
            env.reset(None, &mut obs);
        }
    }
    let (px, py) = (obs[5], obs[6]);
    let away = |k: f32| {
        let mut o = obs.clone();
        // Vref pointing away from the intruder: r·u < 0.
        o[10] = -px * k;
        o[11] = -py * k;
        o
    };
    let act = |p: &mut dyn Policy, o: &[f32]| {
        let mut a = [0.0f32];
        p.act(&env, o, &mut a);
        a[0].to_bits()
    };
    assert_eq!(act(&mut p, &away(1.0)), act(&mut p, &away(3.0)));
    let mut q = u.policy();
    assert_ne!(act(q.as_mut(), &away(1.0)), act(q.as_mut(), &away(3.0)));
    // Resumed, it continues bit for bit; the other setting refuses the checkpoint.
    let e = resumes_and_refuses_the_other_setting(t, &exp, &plain, &path);
    assert!(e.contains("algorithm.ppo.intruder_features"), "{e}");
}

/// The error output of a short `workbench run experiment --set set`, which must fail.
fn refused(experiment: &str, set: &str) -> String {
    let o = common::workbench(&["-q", "run", experiment, "--steps", "512", "--set", set]);
    assert!(!o.status.success(), "`--set {set}` on {experiment} ran");
    common::stderr(&o)
}

#[test]
fn a_sort_needs_intruder_slots_and_a_known_word() {
    for word in ["nearest_first", "most_urgent_first"] {
        let e = refused("static_circle", &format!("ppo.intruder_slots=\"{word}\""));
        assert!(
            e.contains("algorithm.ppo.intruder_slots") && e.contains(word) && e.contains("has 0"),
            "{e}"
        );
    }
    let e = refused("moving_stochastic", "ppo.intruder_slots=\"farthest\"");
    assert!(e.contains("intruder_slots"), "{e}");
    let e = refused(
        "static_circle",
        "ppo.intruder_features=\"closest_approach\"",
    );
    assert!(
        e.contains("algorithm.ppo.intruder_features") && e.contains("has none"),
        "{e}"
    );
}
