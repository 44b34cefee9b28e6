//! Environment behaviour: determinism, terminal conditions, the time limit, uncertainty, and
//! the `straight` baseline against a geometric count.

mod common;

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rapier2d::math::Vector;
use workbench::agents::Straight;
use workbench::protocol::{self, boundary_starts};
use workbench::sim::scenario::Obstacle;
use workbench::sim::{Env, Transition, UasEnv};
use workbench::sim::{VecEnv, make_env};

fn rollout(name: &str, seed: u64, steps: usize) -> (Vec<f32>, Vec<Transition>) {
    let exp = common::exp(name, &[]);
    let mut env = make_env(&exp.scenario, 0);
    let mut rng = Pcg64Mcg::seed_from_u64(99);
    let mut obs = vec![0.0; env.observation_dim()];
    let mut all_obs = Vec::new();
    let mut ts = Vec::new();
    env.reset(Some(seed), &mut obs);
    let mut action = vec![0.0; env.action_dim()];
    for _ in 0..steps {
        action
            .iter_mut()
            .for_each(|a| *a = rng.random_range(-1.0..1.0));
        let t = env.step(&action, &mut obs);
        all_obs.extend_from_slice(&obs);
        ts.push(t);
        if t.done() {
            env.reset(None, &mut obs);
        }
    }
    (all_obs, ts)
}

#[test]
fn same_seed_gives_identical_episodes() {
    for name in [
        "static_circle",
        "static_circle_noisy_position",
        "moving_stochastic",
        "moving_deterministic",
    ] {
        let a = rollout(name, 5, 3000);
        let b = rollout(name, 5, 3000);
        assert_eq!(
            a.0.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            b.0.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            "{name}"
        );
        assert_eq!(a.1, b.1, "{name}");
        let c = rollout(name, 6, 3000);
        if name != "moving_deterministic" {
            assert_ne!(a.0, c.0, "{name}: another seed gives other episodes");
        }
        assert!(
            a.1.iter().any(|t| t.done()),
            "{name}: episodes end within 3000 steps"
        );
    }
}

#[test]
fn vec_env_is_deterministic_and_auto_resets() {
    let exp = common::exp("moving_stochastic", &[]);
    let run = || {
        let mut v = VecEnv::new(4, 11, |s| make_env(&exp.scenario, s));
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        let mut trace = Vec::new();
        let mut finished = 0;
        for _ in 0..1000 {
            let actions: Vec<f32> = (0..4).map(|_| rng.random_range(-1.0..1.0)).collect();
            v.step(&actions);
            trace.extend(v.obs.iter().map(|x| x.to_bits()));
            for (i, done) in v
                .terminated
                .iter()
                .zip(&v.truncated)
                .map(|(a, b)| a | b)
                .enumerate()
            {
                if done {
                    // The observation after auto-reset is a fresh episode's.
                    assert_eq!(v.env(i).unwrapped().info().steps, 0);
                }
            }
            finished += v.drain_finished().len();
        }
        (trace, finished)
    };
    let (a, fa) = run();
    let (b, fb) = run();
    assert_eq!(a, b);
    assert_eq!(fa, fb);
    assert!(
        fa >= 4,
        "random policies finish episodes through the 450-step cap: {fa}"
    );
}

#[test]
fn time_limit_truncates_and_does_not_terminate() {
    let exp = common::exp("moving_stochastic", &["episode.max_steps=5"]);
    let mut env = make_env(&exp.scenario, 0);
    let mut obs = vec![0.0; env.observation_dim()];
    env.reset(Some(1), &mut obs);
    for k in 1..=5 {
        let t = env.step(&[1.0], &mut obs); // circle: never reaches the goal
        assert!(!t.terminated);
        assert_eq!(t.truncated, k == 5);
    }
}

#[test]
fn static_conflict_terminates_with_the_penalty() {
    let exp = common::exp("static_circle", &[]);
    let mut env = UasEnv::new(exp.scenario.clone(), 0);
    let mut obs = vec![0.0; env.observation_dim()];
    // From (600, 1000) the line to the goal passes 92.5 m from the centre of the circle
    // (1160, 1560) r 250: holding the initial heading flies into it.
    env.set_next_start(Some(Vector::new(600.0, 1000.0)));
    env.reset(Some(0), &mut obs);
    let mut last = None;
    for _ in 0..400 {
        let t = env.step(&[0.0], &mut obs);
        if t.done() {
            last = Some(t);
            break;
        }
    }
    let t = last.expect("episode ends");
    assert!(t.terminated && t.info.conflict && !t.info.goal_reached);
    let expected = -0.001 * (t.info.goal_distance_m as f64 / 10.0) - 0.05 - 16.0;
    assert!(
        (t.reward as f64 - expected).abs() < 1e-4,
        "{} vs {expected}",
        t.reward
    );
}

#[test]
fn intruder_conflict_is_paid_but_does_not_end_the_episode() {
    // Intruder 1 starts 500 m north of its usual origin and flies south, passing 100 m west
    // of the hovering ownship at (1000, 2100): |dy| < 111.8 m is a conflict (≈ 11 steps).
    let exp = common::exp(
        "moving_deterministic",
        &["intruders.0.y_m=[2600.0, 2600.0]"],
    );
    let mut env = UasEnv::new(exp.scenario.clone(), 0);
    let mut obs = vec![0.0; env.observation_dim()];
    env.reset(Some(0), &mut obs);
    let mut conflicts = 0;
    let mut after_conflict = false;
    for _ in 0..200 {
        // Hover: speed command 0.
        let t = env.step(&[0.0, -1.0], &mut obs);
        if t.info.conflict {
            conflicts += 1;
            assert!(!t.terminated);
            assert!(
                t.reward < -1.8 + 0.01,
                "conflict step pays −180/100 and more: {}",
                t.reward
            );
        } else if conflicts > 0 {
            after_conflict = true;
        }
    }
    // Closed form: inside the zone while |dy| < √(150² − 100²) = 111.8 m; the intruder is
    // 500 − 20k m north after step k, so steps k = 20..=30 end inside: 11 conflict steps.
    // Step 31 starts inside and ends outside (the ownship's zone exit): not counted again.
    assert!(after_conflict);
    assert_eq!(conflicts, 11);
    assert!((env.info().min_separation_m - 100.0).abs() < 0.01);
    assert_eq!(env.info().conflict_steps, conflicts);
    assert_eq!(
        env.position(),
        Vector::new(1000.0, 2100.0),
        "speed 0 holds position"
    );
}

/// `reward.conflict_radius_m` widens the berth the reward pays for and nothing else: the
/// passing intruder of the test above, with the paid radius at 180 m, is paid for while
/// |dy| < √(180² − 100²) = 149.7 m — steps k = 18..=32 end inside (|500 − 20k| ≤ 140) —
/// four steps more than the 11 the protocol counts, each exactly `conflict · scale` = 1.8
/// dearer; the counted conflicts, the flight and every other step's reward are unchanged.
#[test]
fn a_wider_conflict_radius_pays_the_berth_and_counts_at_the_standard() {
    let fly = |sets: &[&str]| {
        let mut all = vec!["intruders.0.y_m=[2600.0, 2600.0]"];
        all.extend_from_slice(sets);
        let exp = common::exp("moving_deterministic", &all);
        let mut env = UasEnv::new(exp.scenario.clone(), 0);
        let mut obs = vec![0.0; env.observation_dim()];
        env.reset(Some(0), &mut obs);
        (0..60)
            .map(|_| env.step(&[0.0, -1.0], &mut obs))
            .collect::<Vec<_>>()
    };
    let (standard, wide) = (fly(&[]), fly(&["reward.conflict_radius_m=180"]));
    for (k, (a, b)) in (1..).zip(standard.iter().zip(&wide)) {
        assert_eq!(a.info.conflict, b.info.conflict, "step {k}: counted alike");
        assert_eq!(a.info.conflict, (20..=30).contains(&k), "step {k}");
        assert_eq!(a.info.min_separation_m, b.info.min_separation_m);
        let extra = if [18, 19, 31, 32].contains(&k) {
            1.8
        } else {
            0.0
        };
        assert!(
            (a.reward - b.reward - extra).abs() < 1e-5,
            "step {k}: {} against {} (+{extra})",
            b.reward,
            a.reward
        );
    }
    assert_eq!(wide.last().unwrap().info.conflict_steps, 11);
    // The radius at the standard is the standard, to the bit.
    let same = fly(&["reward.conflict_radius_m=150"]);
    assert!(
        standard
            .iter()
            .zip(&same)
            .all(|(a, b)| a.reward.to_bits() == b.reward.to_bits())
    );
    // A radius inside the standard would leave counted conflicts unpaid: refused, named.
    let e = common::load_error("moving_deterministic", &["reward.conflict_radius_m=149"]);
    assert!(
        e.contains("reward.conflict_radius_m") && e.contains("separation_m"),
        "{e}"
    );
    // A goal region wholly within the radius of an obstacle could never be paid as an
    // arrival (a goal step inside the radius is paid as a conflict): refused, named.
    let e = common::load_error("static_circle", &["reward.conflict_radius_m=100000"]);
    assert!(
        e.contains("reward.conflict_radius_m") && e.contains("obstacles[0]"),
        "{e}"
    );
}

#[test]
fn noisy_position_lands_on_the_75_m_ring_one_step_in_ten() {
    let exp = common::exp("static_circle_noisy_position", &[]);
    let mut env = UasEnv::new(exp.scenario.clone(), 0);
    let mut obs = vec![0.0; env.observation_dim()];
    let (mut noisy, mut total) = (0, 0);
    let mut seed = 42;
    while total < 20_000 {
        // Circle near the middle of the map for 100 steps, away from the edges (no clamping).
        env.set_next_start(Some(Vector::new(2000.0, 2000.0)));
        env.reset(Some(seed), &mut obs);
        seed += 1;
        for _ in 0..100 {
            let before = env.position();
            let t = env.step(&[0.3], &mut obs);
            if t.done() {
                break;
            }
            let h = env.heading();
            let exact = before + env.speed() * Vector::new(h.cos(), h.sin());
            let off = (env.position() - exact).length();
            total += 1;
            if off > 1e-2 {
                assert!((off - 75.0).abs() < 0.05, "noise lands on the ring: {off}");
                noisy += 1;
            }
        }
    }
    let rate = noisy as f64 / total as f64;
    assert!((rate - 0.1).abs() < 0.015, "rate {rate}");
}

/// Whether the straight segment from `a` to `b` comes within (or touches) obstacle `o`.
fn segment_hits(o: &Obstacle, a: [f64; 2], b: [f64; 2]) -> bool {
    match o {
        Obstacle::Circle {
            center_m: c,
            radius_m: r,
        } => {
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let t =
                (((c[0] - a[0]) * dx + (c[1] - a[1]) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
            let (px, py) = (a[0] + t * dx - c[0], a[1] + t * dy - c[1]);
            (px * px + py * py).sqrt() <= *r
        }
        Obstacle::Rectangle { x_m, y_m } => {
            // Liang–Barsky clipping of the segment against the rectangle.
            let (mut t0, mut t1) = (0.0f64, 1.0f64);
            let d = [b[0] - a[0], b[1] - a[1]];
            for (k, lo, hi) in [(0, x_m[0], x_m[1]), (1, y_m[0], y_m[1])] {
                if d[k].abs() < 1e-12 {
                    if a[k] < lo || a[k] > hi {
                        return false;
                    }
                } else {
                    let (mut ta, mut tb) = ((lo - a[k]) / d[k], (hi - a[k]) / d[k]);
                    if ta > tb {
                        std::mem::swap(&mut ta, &mut tb);
                    }
                    t0 = t0.max(ta);
                    t1 = t1.min(tb);
                }
            }
            t0 <= t1
        }
    }
}

#[test]
fn straight_fails_exactly_where_the_segment_to_the_goal_region_crosses_an_obstacle() {
    for name in ["static_circle", "static_rect"] {
        let exp = common::exp(name, &[]);
        let goal = exp.scenario.goal.position_m;
        let expected_fail: Vec<bool> = boundary_starts(&exp.scenario.map, 100.0)
            .into_iter()
            .map(|s| {
                let (dx, dy) = (goal[0] - s[0], goal[1] - s[1]);
                let len = (dx * dx + dy * dy).sqrt();
                let k = (len - exp.scenario.goal.radius_m) / len;
                let end = [s[0] + k * dx, s[1] + k * dy];
                exp.scenario
                    .obstacles
                    .iter()
                    .any(|o| segment_hits(o, s, end))
            })
            .collect();
        let (summary, _) = protocol::evaluate(&exp, &mut Straight);
        let got_fail: Vec<bool> = summary.per_episode.iter().map(|m| !m.success).collect();
        assert_eq!(got_fail, expected_fail, "{name}");
        let failures = expected_fail.iter().filter(|f| **f).count();
        assert_eq!(summary.episodes - summary.successes, failures);
        assert!(
            failures > 20 && failures < 80,
            "{name}: {failures} failures"
        );
        // Straight flights that succeed fly the straight line: ratio 1 up to the last step.
        let r = summary.spread("path_ratio").unwrap();
        assert!(r.min >= 0.999 && r.max < 1.0 + 20.0 / 1000.0, "{r:?}");
    }
}

#[test]
fn a_pass_through_a_zone_between_two_samples_is_one_conflict_step() {
    // A fast intruder 100 m west of the hovering ownship crosses its 150 m zone within one
    // step: both sampled positions are √(100² + 499²) ≈ 508.9 m away, the flown segment
    // comes within 100 m.
    let exp = common::exp(
        "moving_deterministic",
        &[
            "intruders.0.y_m=[2599.0, 2599.0]",
            "intruders.0.speed_mps=998.0",
        ],
    );
    let mut env = UasEnv::new(exp.scenario.clone(), 0);
    let mut obs = vec![0.0; env.observation_dim()];
    env.reset(Some(0), &mut obs);
    let t = env.step(&[0.0, -1.0], &mut obs);
    assert!(t.info.conflict, "the step passed through the zone");
    assert!(
        (t.info.separation_m - 100f32.hypot(499.0)).abs() < 0.05,
        "{}",
        t.info.separation_m
    );
    assert!((t.info.min_separation_m - 100.0).abs() < 0.01);
    let t = env.step(&[0.0, -1.0], &mut obs);
    assert!(!t.info.conflict);
    assert_eq!(t.info.conflict_steps, 1);
}

#[test]
fn every_intruder_origin_obeys_the_spawn_rule() {
    // The box of intruder 2 (200–650 m) leaves no point 700 m from some starts; those starts
    // are drawn again instead of keeping a draw that breaks the rule.
    let exp = common::exp("moving_stochastic", &[]);
    let min_d = exp.scenario.spawn.min_intruder_distance_m as f32;
    let mut env = UasEnv::new(exp.scenario.clone(), 0);
    let mut obs = vec![0.0; env.observation_dim()];
    for seed in 0..3000 {
        env.reset(Some(seed), &mut obs);
        for (j, i) in env.intruders().iter().enumerate() {
            let (ds, dg) = (
                i.position.distance(env.start()),
                i.position.distance(env.goal()),
            );
            assert!(
                ds >= min_d && dg >= min_d,
                "seed {seed}, intruder {j}: {ds} / {dg} m"
            );
        }
        assert!(
            env.info().min_separation_m >= 150.0,
            "seed {seed}: starts in conflict"
        );
    }
    // A rule no configuration can meet is refused when the experiment loads.
    let e = common::load_error("moving_stochastic", &["spawn.min_intruder_distance_m=3000"]);
    assert!(
        e.contains("spawn.min_intruder_distance_m") && e.contains("cannot be met"),
        "{e}"
    );
}

#[test]
fn validation_episodes_never_coincide_with_the_test_protocol() {
    // Intruder case: seeds far from the 500 test seeds.
    let exp = common::exp("moving_stochastic", &[]);
    let test: Vec<u64> = protocol::episodes(&exp.scenario)
        .iter()
        .map(|e| e.seed)
        .collect();
    let val = protocol::validation_episodes(&exp.scenario, 300);
    assert_eq!(val.len(), 300);
    assert!(
        val.iter()
            .all(|v| !test.contains(&v.seed) && v.start.is_none())
    );
    // Static case: boundary points on the 10 m start grid that are not test starts.
    let exp = common::exp("static_circle", &[]);
    let test = boundary_starts(&exp.scenario.map, 100.0);
    let val = protocol::validation_episodes(&exp.scenario, 400);
    let mut distinct = std::collections::HashSet::new();
    for v in &val {
        let [x, y] = v.start.unwrap();
        let on_edge = x == 0.0 || x == 4000.0 || y == 0.0 || y == 4000.0;
        assert!(on_edge && x % 10.0 == 0.0 && y % 10.0 == 0.0, "({x}, {y})");
        assert!(!test.contains(&[x, y]), "({x}, {y}) is a test start");
        distinct.insert((x as i64, y as i64));
    }
    assert!(distinct.len() > 300, "{} distinct starts", distinct.len());
    // Seeded: the same list every time.
    assert_eq!(val, protocol::validation_episodes(&exp.scenario, 400));
}
