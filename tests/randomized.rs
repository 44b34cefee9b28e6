//! Randomised scenarios: distributions in place of values, nearest-k observations, counts,
//! the curriculum — seeded, within their support, and leaving the paper's cases bit for bit.

mod common;

use std::sync::Arc;

use workbench::experiment::BUILTIN;
use workbench::sim::{Env, Scenario, make_env, make_training_env};

/// Flies `steps` steps of `scenario` from `seed` with a fixed turning pattern and returns
/// every observation, as bits (`training`: drawing its distributions, fully wide).
fn observations(scenario: &Arc<Scenario>, seed: u64, training: bool, steps: usize) -> Vec<u32> {
    let mut env = if training {
        let mut e = make_training_env(scenario, seed);
        e.unwrapped_mut().set_training_progress(1.0);
        e
    } else {
        make_env(scenario, seed)
    };
    let mut obs = vec![0.0; env.observation_dim()];
    let mut out = Vec::new();
    env.reset(Some(seed), &mut obs);
    out.extend(obs.iter().map(|x| x.to_bits()));
    let mut action = vec![0.0; env.action_dim()];
    for t in 0..steps {
        action[0] = ((t % 7) as f32 - 3.0) / 3.0;
        if env.step(&action, &mut obs).done() {
            env.reset(None, &mut obs);
        }
        out.extend(obs.iter().map(|x| x.to_bits()));
    }
    out
}

/// Steps `a` and `b` (one restored from the other's state) 30 times with `action` from the
/// observation `obs`: every reward and observation the same, bit for bit.
fn flies_alike(a: &mut impl Env, b: &mut impl Env, obs: &[f32], action: &[f32]) {
    let (mut oa, mut ob) = (obs.to_vec(), obs.to_vec());
    for _ in 0..30 {
        let ta = a.step(action, &mut oa);
        let tb = b.step(action, &mut ob);
        assert_eq!(ta.reward.to_bits(), tb.reward.to_bits());
        assert_eq!(
            oa.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            ob.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
    }
}

/// The nearest k with k equal to the count is today's observation, bit for bit, on every
/// paper case (training environments included: no distribution, nothing drawn).
#[test]
fn nearest_k_at_the_count_is_the_paper_observation_bit_for_bit() {
    for (name, _) in BUILTIN {
        let plain = common::exp(name, &[]);
        let (ni, no) = (
            plain.scenario.intruders.len(),
            plain.scenario.obstacles.len(),
        );
        let set_i = format!("observation.nearest_intruders={ni}");
        let set_o = format!("observation.nearest_obstacles={no}");
        let slotted = common::exp(name, &[&set_i, &set_o]);
        assert_eq!(
            plain.scenario.observation_dim(),
            slotted.scenario.observation_dim()
        );
        for seed in [1, 2] {
            let a = observations(&plain.scenario, seed, false, 600);
            assert_eq!(
                a,
                observations(&slotted.scenario, seed, false, 600),
                "{name}"
            );
            assert_eq!(a, observations(&plain.scenario, seed, true, 600), "{name}");
        }
    }
}

/// Fewer slots than intruders: the slots hold the nearest, in listed order; more slots than
/// intruders: the empty ones read as a hazard at rest far ahead.
#[test]
fn nearest_k_keeps_the_nearest_in_listed_order_and_pads_the_rest() {
    let exp = common::exp("moving_stochastic", &["observation.nearest_intruders=2"]);
    assert_eq!(exp.scenario.observation_dim(), 5 + 7 * 2);
    let mut env = make_env(&exp.scenario, 3);
    let mut obs = vec![0.0; env.observation_dim()];
    env.reset(Some(3), &mut obs);
    let u = env.unwrapped();
    let p = u.position();
    let mut d: Vec<(f32, usize)> = u
        .intruders()
        .iter()
        .enumerate()
        .map(|(i, x)| ((x.position - p).length(), i))
        .collect();
    d.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut kept = [d[0].1, d[1].1];
    kept.sort();
    let scale = exp.scenario.observation.intruder_distance_scale_m as f32;
    for (slot, &i) in kept.iter().enumerate() {
        let dist = (u.intruders()[i].position - p).length();
        assert!(
            (obs[5 + 7 * slot + 4] - dist / scale).abs() < 1e-4,
            "slot {slot}"
        );
    }
    // Five slots for three intruders: two padded, at 4 position scales straight ahead.
    let exp = common::exp("moving_stochastic", &["observation.nearest_intruders=5"]);
    let mut env = make_env(&exp.scenario, 3);
    let mut obs5 = vec![0.0; env.observation_dim()];
    env.reset(Some(3), &mut obs5);
    assert_eq!(
        &obs5[..5 + 21],
        &observations(&common::exp("moving_stochastic", &[]).scenario, 3, false, 0)
            .iter()
            .map(|b| f32::from_bits(*b))
            .collect::<Vec<_>>()[..]
    );
    let o = &exp.scenario.observation;
    for slot in 3..5 {
        let w = &obs5[5 + 7 * slot..5 + 7 * (slot + 1)];
        let far = 4.0 * o.intruder_position_scale_m as f32;
        assert!(
            (w[0] - far / o.intruder_position_scale_m as f32).abs() < 1e-5,
            "{w:?}"
        );
        assert!(w[1].abs() < 1e-6, "{w:?}");
        assert_eq!((w[2], w[3]), (0.0, 0.0));
        assert!(
            (w[4] - far / o.intruder_distance_scale_m as f32).abs() < 1e-3,
            "{w:?}"
        );
    }
}

/// A distribution in place of a value: training episodes draw it (seeded, in its support),
/// the protocols fly the nominal value, the resolved file round-trips it.
#[test]
fn a_randomised_field_is_drawn_per_training_episode_and_nominal_in_evaluation() {
    let exp = common::exp(
        "moving_stochastic",
        &["intruders.0.speed_mps={ uniform = [10.0, 30.0], from = 20.0 }"],
    );
    let s = &exp.scenario;
    assert_eq!(
        s.intruders[0].speed_mps, 20.0,
        "the typed field holds the nominal"
    );
    assert_eq!(s.randomize.len(), 1);
    assert_eq!(s.randomize[0].field, "intruders[0].speed_mps");
    let speeds = |training: bool, seed: u64| -> Vec<f32> {
        let mut env = if training {
            make_training_env(s, seed)
        } else {
            make_env(s, seed)
        };
        let mut obs = vec![0.0; env.observation_dim()];
        (0..200)
            .map(|k| {
                env.reset(Some(seed + k), &mut obs);
                env.unwrapped().intruders()[0].velocity.length()
            })
            .collect()
    };
    let drawn = speeds(true, 1);
    assert!(
        drawn
            .iter()
            .all(|v| (10.0 - 1e-3..=30.0 + 1e-3).contains(v)),
        "{drawn:?}"
    );
    let (lo, hi) = drawn
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    assert!(lo < 11.0 && hi > 29.0, "the support is covered: {lo}–{hi}");
    assert_eq!(drawn, speeds(true, 1), "seeded");
    assert!(speeds(false, 1).iter().all(|v| (v - 20.0).abs() < 1e-4));
    // The resolved file keeps the distribution in its place.
    let text = exp.to_toml();
    assert!(
        text.contains("uniform") && text.contains("from = 20.0"),
        "{text}"
    );
    let again = workbench::experiment::file::parse(&text).unwrap();
    assert_eq!(&again, exp.as_ref());
}

/// More intruders than listed (the list repeats) under a fixed observation width, a
/// curriculum that starts at the nominal case, and a mid-episode checkpoint of a drawn
/// episode that resumes bit for bit.
#[test]
fn counts_curriculum_and_resume_of_a_randomised_episode() {
    let exp = common::exp(
        "moving_stochastic",
        &[
            "spawn.intruder_count={ choice = [3, 4, 5], from = 3 }",
            "intruders.1.heading_deg={ from = [0.0, 90.0], to = [-45.0, 135.0] }",
            "curriculum={ start = 0.25, end = 0.75 }",
        ],
    );
    let s = &exp.scenario;
    assert_eq!(s.observation_dim(), 5 + 21, "the paper's layout");
    let mut env = make_training_env(s, 5);
    let mut obs = vec![0.0; env.observation_dim()];
    // Progress 0: width 0, every episode the nominal one.
    for k in 0..50 {
        env.reset(Some(k), &mut obs);
        assert_eq!(env.unwrapped().intruders().len(), 3);
    }
    env.unwrapped_mut().set_training_progress(1.0);
    let mut counts = [0usize; 6];
    for k in 0..300 {
        env.reset(Some(k), &mut obs);
        counts[env.unwrapped().intruders().len()] += 1;
        assert_eq!(obs.len(), 26);
    }
    assert!(
        counts[3] > 60 && counts[4] > 60 && counts[5] > 60,
        "{counts:?}"
    );
    // A drawn episode's state, mid-flight, restores into a fresh environment.
    env.reset(Some(1234), &mut obs);
    let action = vec![0.3f32];
    for _ in 0..20 {
        env.step(&action, &mut obs);
    }
    let state = env.unwrapped().state();
    let mut fresh = make_training_env(s, 0);
    fresh.unwrapped_mut().set_training_progress(1.0);
    fresh.unwrapped_mut().restore(&state).unwrap();
    assert_eq!(
        fresh.unwrapped().intruders().len(),
        env.unwrapped().intruders().len()
    );
    flies_alike(&mut env, &mut fresh, &obs, &action);
}

/// `observation.intruder_order = "shuffled"`: each training episode lists its intruders
/// (and so fills their slots) in a fresh, seeded, uniformly drawn order, every order
/// occurring; the protocols keep the listed order; a shuffled episode resumes bit for bit.
#[test]
fn shuffled_intruders_are_a_seeded_permutation_per_training_episode() {
    let exp = common::exp(
        "moving_stochastic",
        &["observation.intruder_order=\"shuffled\""],
    );
    let s = &exp.scenario;
    let listed: Vec<[f64; 2]> = s.intruders.iter().map(|i| i.heading_deg).collect();
    // Which listed entry each slot holds, identified by its heading range (distinct here).
    let order = |episode: &Scenario| -> Vec<usize> {
        episode
            .intruders
            .iter()
            .map(|i| listed.iter().position(|h| *h == i.heading_deg).unwrap())
            .collect()
    };
    let orders = |seed: u64| -> Vec<Vec<usize>> {
        let mut env = make_training_env(s, seed);
        let mut obs = vec![0.0; env.observation_dim()];
        (0..600)
            .map(|k| {
                env.reset(Some(seed + k), &mut obs);
                order(env.unwrapped().scenario())
            })
            .collect()
    };
    let drawn = orders(3);
    assert_eq!(drawn, orders(3), "seeded");
    let mut seen = std::collections::BTreeMap::new();
    for o in &drawn {
        let mut sorted = o.clone();
        sorted.sort_unstable();
        assert_eq!(
            sorted,
            [0, 1, 2],
            "a permutation of the listed entries: {o:?}"
        );
        *seen.entry(o.clone()).or_insert(0usize) += 1;
    }
    // All 3! orders, each near 100 of 600 (binomial sd 9.1).
    assert_eq!(seen.len(), 6, "{seen:?}");
    assert!(seen.values().all(|&n| (60..=140).contains(&n)), "{seen:?}");
    // The protocols fly the listed order, as the unshuffled case does, bit for bit.
    let plain = common::exp("moving_stochastic", &[]);
    assert_eq!(
        observations(s, 9, false, 300),
        observations(&plain.scenario, 9, false, 300)
    );
    let mut env = make_env(s, 1);
    let mut obs = vec![0.0; env.observation_dim()];
    for k in 0..20 {
        env.reset(Some(k), &mut obs);
        assert_eq!(order(env.unwrapped().scenario()), [0, 1, 2]);
    }
    // A shuffled episode's state, mid-flight, restores into a fresh environment.
    let mut env = make_training_env(s, 5);
    let mut k = 0;
    loop {
        env.reset(Some(100 + k), &mut obs);
        if order(env.unwrapped().scenario()) != [0, 1, 2] {
            break;
        }
        k += 1;
    }
    let action = vec![0.3f32];
    for _ in 0..20 {
        env.step(&action, &mut obs);
    }
    let state = env.unwrapped().state();
    let mut fresh = make_training_env(s, 0);
    fresh.unwrapped_mut().restore(&state).unwrap();
    assert_eq!(
        order(fresh.unwrapped().scenario()),
        order(env.unwrapped().scenario())
    );
    flies_alike(&mut env, &mut fresh, &obs, &action);
}

/// Bad distributions are refused before any work, naming the field.
#[test]
fn bad_randomisations_are_errors_naming_the_field() {
    // `name` from the experiments folder, or (absent there) the built-in cases.
    let load_from = |name: &str, dir: &std::path::Path, set: &[&str]| {
        let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        workbench::experiment::load(name, dir, &set)
            .unwrap_err()
            .to_string()
    };
    let load = |set: &[&str]| {
        load_from(
            "moving_stochastic",
            std::path::Path::new("no-such-dir"),
            set,
        )
    };
    let e = load(&["intruders.0.speed_mps={ uniform = [30.0, 20.0] }"]);
    assert!(
        e.contains("intruders[0].speed_mps") && e.contains("inverted"),
        "{e}"
    );
    let e = load(&["intruders.0.speed_mps={ normal = [20.0, 2.0] }"]);
    assert!(e.contains("unknown distribution `normal`"), "{e}");
    let e = load(&[
        "intruders.0.speed_mps={ uniform = [10.0, 30.0] }",
        "curriculum={ start = 0.6, end = 0.2 }",
    ]);
    assert!(
        e.contains("curriculum.end") && e.contains("before it starts"),
        "{e}"
    );
    let e = load(&["spawn.obstacle_count=1"]);
    assert!(
        e.contains("spawn.obstacle_count") && e.contains("0 are listed"),
        "{e}"
    );
    // A support that leaves the field's limits.
    let e = load(&["intruders.0.speed_mps={ uniform = [10.0, 50000.0] }"]);
    assert!(
        e.contains("intruders[0].speed_mps") && e.contains("50000"),
        "{e}"
    );
    let e = load(&["observation.intruder_order=\"random\""]);
    assert!(e.contains("observation.intruder_order"), "{e}");
    let e = load_from(
        "multi_crossing_4",
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments"),
        &["observation.intruder_order=\"shuffled\""],
    );
    assert!(
        e.contains("observation.intruder_order") && e.contains("multi-agent"),
        "{e}"
    );
    let e = load(&["curriculum={ start = 0.1, end = 0.2 }"]);
    assert!(
        e.contains("nothing in this scenario takes a distribution"),
        "{e}"
    );
}

/// The same through the binary: the error names the field and nothing runs.
#[test]
fn the_binary_refuses_a_bad_distribution() {
    let o = common::workbench(&[
        "eval",
        "moving_stochastic",
        "--policy",
        "straight",
        "--set",
        "goal.position_m.0={ uniform = [900.0, 900.0] }",
    ]);
    assert!(!o.status.success());
    let e = common::stderr(&o);
    assert!(
        e.contains("goal.position_m[0]") && e.contains("empty or inverted"),
        "{e}"
    );
}

/// Each shipped `<case>_robust` experiment is its case at the nominal values — the same
/// world, observation layout and protocols, and but for the berths (and moving_stochastic_robust's
/// smoothness penalty) the same reward — with distributions to train on.
#[test]
fn the_robust_experiments_are_their_cases_at_the_nominal_values() {
    for (robust, case) in [
        ("moving_stochastic_robust", "moving_stochastic"),
        (
            "static_circle_noisy_position_robust",
            "static_circle_noisy_position",
        ),
    ] {
        let r = common::exp(robust, &[]);
        let c = common::exp(case, &[]);
        assert!(r.scenario.randomize.len() >= 4, "{robust}");
        assert!(r.scenario.curriculum.is_some(), "{robust}");
        assert_eq!(r.scenario.observation_dim(), c.scenario.observation_dim());
        let mut nominal = r.scenario.nominal_episode();
        nominal.name = c.scenario.name.clone();
        nominal.summary = c.scenario.summary.clone();
        if robust == "moving_stochastic_robust" {
            // Trained on a wider berth and the smoothness penalty (the file says why); the
            // reward is training's only: the protocols score successes, their conflicts at
            // the case's separation (the equality below checks `[safety]`).
            let (rw, cw) = (&nominal.reward, &c.scenario.reward);
            assert_eq!(
                (rw.c_3, rw.conflict, rw.c_turn, rw.conflict_radius_m),
                (18.0, 500.0, 0.05, Some(200.0)),
                "{robust}"
            );
            assert_eq!(
                (cw.c_3, cw.conflict, cw.c_turn, cw.conflict_radius_m),
                (12.0, 180.0, 0.0, None),
                "{robust}"
            );
            // Every other reward term is the case's (the equality below checks them).
            nominal.reward.c_3 = cw.c_3;
            nominal.reward.conflict = cw.conflict;
            nominal.reward.c_turn = cw.c_turn;
            nominal.reward.conflict_radius_m = None;
        } else {
            // Trained on a berth of the nominal 75 m jump; conflicts counted on entering.
            assert_eq!(nominal.reward.conflict_radius_m, Some(75.0), "{robust}");
            assert_eq!(c.scenario.reward.conflict_radius_m, None, "{robust}");
            nominal.reward.conflict_radius_m = None;
        }
        assert_eq!(nominal, c.scenario.nominal_episode(), "{robust}");
        // Trained as its case, but for moving_stochastic_robust's entropy bonus (0: with the
        // paper's 0.01 its policy's spread runs away on the randomised case; the file says so),
        // its batch (128 environments), the policy's stages on the intruder slots (sorted
        // nearest first, read as closest approaches) and its 2×128 networks.
        let mut trained = r.algorithm.clone();
        if robust == "moving_stochastic_robust" {
            use workbench::agents::ppo::closest_approach::IntruderFeatures;
            use workbench::agents::ppo::slots::IntruderSlots;
            let p = &trained.ppo;
            assert_eq!(
                (
                    p.ent_coef,
                    p.num_envs,
                    p.intruder_slots,
                    p.intruder_features
                ),
                (
                    0.0,
                    128,
                    IntruderSlots::NearestFirst,
                    IntruderFeatures::ClosestApproach
                ),
                "{robust}"
            );
            assert_eq!(r.network.actor.hidden, [128, 128], "{robust}");
            assert_eq!(r.network.critic.hidden, [128, 128], "{robust}");
            trained.ppo.ent_coef = c.algorithm.ppo.ent_coef;
            trained.ppo.num_envs = c.algorithm.ppo.num_envs;
            trained.ppo.intruder_slots = c.algorithm.ppo.intruder_slots;
            trained.ppo.intruder_features = c.algorithm.ppo.intruder_features;
        } else {
            assert_eq!(r.network, c.network, "{robust}");
        }
        assert_eq!(trained, c.algorithm, "{robust}: trained as its case");
        // Its protocol flies the case: the same episodes, bit for bit.
        let a = observations(&r.scenario, 9, false, 300);
        assert_eq!(a, observations(&c.scenario, 9, false, 300), "{robust}");
        assert_ne!(
            a,
            observations(&r.scenario, 9, true, 300),
            "{robust} trains on draws"
        );
    }
}
