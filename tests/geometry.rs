//! Frame transform, boundary starts and rapier distances against closed forms.

mod common;

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rapier2d::math::Vector;
use workbench::protocol::boundary_starts;
use workbench::sim::airspace::Airspace;
use workbench::sim::observation::{ObservationInput, RobotFrame};
use workbench::sim::scenario::Obstacle;

fn close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn robot_frame_puts_the_goal_on_the_x_axis() {
    let f = RobotFrame::new(
        Vector::new(100.0, 100.0),
        Vector::new(100.0, 1100.0),
        Vector::X,
    );
    let g = f.point(Vector::new(100.0, 1100.0));
    assert!(close(g.x, 1000.0, 1e-3) && close(g.y, 0.0, 1e-3));
    // A point to the east of a north-bound ownship lies on its right: negative y.
    let p = f.point(Vector::new(200.0, 600.0));
    assert!(close(p.x, 500.0, 1e-3) && close(p.y, -100.0, 1e-3), "{p:?}");
    // At the goal the frame follows the heading.
    let f = RobotFrame::new(
        Vector::new(5.0, 5.0),
        Vector::new(5.0, 5.0),
        Vector::new(0.0, -1.0),
    );
    assert_eq!(f.ex, Vector::new(0.0, -1.0));
}

#[test]
fn static_observation_of_a_known_state() {
    let exp = common::exp("static_circle", &[]);
    // Ownship at (0, 0) flying north at 20 m/s toward a goal at (0, 1000); one obstacle
    // centre at (100, 500) and three more.
    let centers = [
        Vector::new(100.0, 500.0),
        Vector::new(0.0, 2000.0),
        Vector::new(-300.0, 0.0),
        Vector::new(0.0, -400.0),
    ];
    let mut obs = vec![0.0; exp.scenario.observation_dim()];
    assert_eq!(obs.len(), 11);
    exp.scenario.observation.write(
        &ObservationInput {
            position: Vector::ZERO,
            velocity: Vector::new(0.0, 20.0),
            heading_dir: Vector::Y,
            goal: Vector::new(0.0, 1000.0),
            obstacle_centers: &centers,
            intruders: &[],
            learner: None,
        },
        &mut obs,
    );
    let d_scale = 5656.854;
    let expected = [
        1000.0 / d_scale, // d_g
        1.0,              // v_x = 20 / 20
        0.0,              // v_y
        -100.0 / 4000.0,  // P_y of (100, 500): right of the track
        (100.0f32 * 100.0 + 500.0 * 500.0).sqrt() / d_scale,
        0.0,
        2000.0 / d_scale,
        300.0 / 4000.0, // (-300, 0) lies left: +y
        300.0 / d_scale,
        0.0,
        400.0 / d_scale,
    ];
    for (k, (a, b)) in obs.iter().zip(expected).enumerate() {
        assert!(close(*a, b, 1e-5), "entry {k}: {a} vs {b}");
    }
}

#[test]
fn intruder_observation_of_a_known_state() {
    let exp = common::exp("moving_stochastic", &[]);
    let intruders = [
        (Vector::new(1300.0, 400.0), Vector::new(-20.0, 0.0)),
        (Vector::new(1000.0, 150.0), Vector::new(0.0, 20.0)),
        (Vector::new(0.0, 0.0), Vector::new(0.0, 0.0)),
    ];
    let mut obs = vec![0.0; exp.scenario.observation_dim()];
    assert_eq!(obs.len(), 26);
    exp.scenario.observation.write(
        &ObservationInput {
            position: Vector::new(1000.0, 0.0),
            velocity: Vector::new(0.0, 20.0),
            heading_dir: Vector::Y,
            goal: Vector::new(1000.0, 2000.0),
            obstacle_centers: &[],
            intruders: &intruders,
            learner: None,
        },
        &mut obs,
    );
    let g = 2828.4272;
    #[rustfmt::skip]
    let expected = [
        2000.0 / g, 0.5, 0.0, 2000.0 / g, 0.0,          // d_g, v, goal vector
        0.2, -0.15, 0.0, 0.5, 500.0 / 150.0, 0.5, -0.5, // (1300, 400) moving west
        0.075, 0.0, 0.5, 0.0, 1.0, 0.0, 0.0,            // 150 m ahead, same velocity
        0.0, 0.5, 0.0, 0.0, 1000.0 / 150.0, 0.5, 0.0,   // 1000 m to the left, still
    ];
    for (k, (a, b)) in obs.iter().zip(expected).enumerate() {
        assert!(close(*a, b, 1e-5), "entry {k}: {a} vs {b}");
    }
}

#[test]
fn boundary_starts_are_160_distinct_points_100_m_apart() {
    let exp = common::exp("static_circle", &[]);
    let starts = boundary_starts(&exp.scenario.map, 100.0);
    assert_eq!(starts.len(), 160);
    for p in &starts {
        let on_edge = p[0] == 0.0 || p[0] == 4000.0 || p[1] == 0.0 || p[1] == 4000.0;
        let inside = (0.0..=4000.0).contains(&p[0]) && (0.0..=4000.0).contains(&p[1]);
        assert!(on_edge && inside, "{p:?}");
    }
    let mut sorted = starts.clone();
    sorted.sort_by(|a, b| a.partial_cmp(b).unwrap());
    sorted.dedup();
    assert_eq!(sorted.len(), 160, "points are distinct");
    for k in 0..160 {
        let (a, b) = (starts[k], starts[(k + 1) % 160]);
        let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
        assert!((d - 100.0).abs() < 1e-9, "{a:?} -> {b:?}: {d}");
    }
    // All four corners are in the set.
    for c in [[0.0, 0.0], [4000.0, 0.0], [4000.0, 4000.0], [0.0, 4000.0]] {
        assert!(starts.contains(&c), "{c:?}");
    }
}

fn closed_form_distance(o: &Obstacle, p: [f32; 2]) -> f32 {
    match o {
        Obstacle::Circle { center_m, radius_m } => {
            let d =
                ((p[0] - center_m[0] as f32).powi(2) + (p[1] - center_m[1] as f32).powi(2)).sqrt();
            (d - *radius_m as f32).max(0.0)
        }
        Obstacle::Rectangle { x_m, y_m } => {
            let dx = (x_m[0] as f32 - p[0]).max(0.0).max(p[0] - x_m[1] as f32);
            let dy = (y_m[0] as f32 - p[1]).max(0.0).max(p[1] - y_m[1] as f32);
            (dx * dx + dy * dy).sqrt()
        }
    }
}

#[test]
fn rapier_distances_equal_closed_forms() {
    let mut rng = Pcg64Mcg::seed_from_u64(7);
    for name in ["static_circle", "static_rect"] {
        let exp = common::exp(name, &[]);
        let air = Airspace::new(&exp.scenario);
        assert_eq!(air.obstacle_count(), 4);
        let mut inside = 0;
        for _ in 0..20_000 {
            let p = [
                rng.random_range(0.0..4000.0f32),
                rng.random_range(0.0..4000.0f32),
            ];
            for (i, o) in exp.scenario.obstacles.iter().enumerate() {
                let want = closed_form_distance(o, p);
                let got = air.obstacle_distance(i, Vector::new(p[0], p[1]));
                assert!(
                    (got - want).abs() < 0.01,
                    "{name} obstacle {i} at {p:?}: {got} vs {want}"
                );
                inside += (want == 0.0) as usize;
            }
        }
        assert!(inside > 100, "the sample covers obstacle interiors");
    }
}

#[test]
fn intruder_zones_follow_the_kinematic_bodies() {
    let exp = common::exp("moving_stochastic", &[]);
    let mut air = Airspace::new(&exp.scenario);
    air.set_intruder_positions([
        Vector::new(100.0, 100.0),
        Vector::new(500.0, 0.0),
        Vector::new(0.0, 900.0),
    ]);
    assert_eq!(air.intruder_position(1), Vector::new(500.0, 0.0));
    assert!(air.in_intruder_zone(0, Vector::new(200.0, 200.0))); // 141 m < 150 m
    assert!(!air.in_intruder_zone(0, Vector::new(210.0, 210.0))); // 156 m
    // Head-on at 40 m/s closing speed from 1000 m: the 150 m zone (+10 m margin) is reached
    // after (1000 − 160) / 40 = 21 s.
    let t = air
        .intruder_time_to_conflict(
            1,
            Vector::new(-500.0, 0.0),
            Vector::new(20.0, 0.0),
            Vector::new(-20.0, 0.0),
            10.0,
            60.0,
        )
        .expect("conflict ahead");
    assert!((t - 21.0).abs() < 0.01, "{t}");
    // Moving away: no conflict.
    assert!(
        air.intruder_time_to_conflict(
            1,
            Vector::new(-500.0, 0.0),
            Vector::new(-20.0, 0.0),
            Vector::new(10.0, 0.0),
            10.0,
            60.0
        )
        .is_none()
    );
}
