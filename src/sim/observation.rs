//! The state representation of paper §3.1 (eqs. 5–8) in the robot-centric frame of
//! Chen et al. (2017): origin at the ownship, x axis pointing at the goal.

use rapier2d::math::Vector;

use crate::sim::scenario::Observation;
use crate::sim::scenario::multi::Control;

/// The robot-centric frame: unit vectors `ex` (toward the goal) and `ey` (ex turned +90°).
#[derive(Debug, Clone, Copy)]
pub struct RobotFrame {
    /// The ownship's position.
    pub origin: Vector,
    /// Unit vector toward the goal.
    pub ex: Vector,
    /// `ex` turned by +90°.
    pub ey: Vector,
}

impl RobotFrame {
    /// Frame at `origin` with x toward `goal`. At the goal itself (no direction) the frame
    /// falls back to the heading direction `fallback_dir`.
    pub fn new(origin: Vector, goal: Vector, fallback_dir: Vector) -> Self {
        let to_goal = goal - origin;
        let len = to_goal.length();
        let ex = if len > 1e-6 {
            to_goal / len
        } else {
            fallback_dir
        };
        RobotFrame {
            origin,
            ex,
            ey: Vector::new(-ex.y, ex.x),
        }
    }

    /// A free vector (velocity) in frame coordinates.
    pub fn vector(&self, v: Vector) -> Vector {
        Vector::new(v.dot(self.ex), v.dot(self.ey))
    }

    /// A world point in frame coordinates.
    pub fn point(&self, p: Vector) -> Vector {
        self.vector(p - self.origin)
    }
}

/// What the observation is built from: the ownship, the goal, obstacle centres, intruders.
pub struct ObservationInput<'a> {
    /// Ownship position (m).
    pub position: Vector,
    /// Ownship velocity (m/s).
    pub velocity: Vector,
    /// Unit vector of the ownship's heading.
    pub heading_dir: Vector,
    /// Goal position (m).
    pub goal: Vector,
    /// Centres of the static obstacles (m).
    pub obstacle_centers: &'a [Vector],
    /// (position, velocity) of every intruder.
    pub intruders: &'a [(Vector, Vector)],
    /// Who flies each intruder (`None`: scripted): `Some` adds the learner feature to every
    /// slot, 1 for a learning aircraft (a multi-agent scenario's `multi.learner_feature`).
    pub learner: Option<&'a [Option<Control>]>,
}

impl Observation {
    /// Writes `s = [s0, w^1 … w^n]` into `out` (length = `Scenario::observation_dim`):
    /// - s0 = [d_g, v_x, v_y] (eq. 5), plus [g_x, g_y] when `goal_vector` (eq. 7);
    /// - per obstacle w = [P_y, d] (eq. 6): centre's y in the frame, distance to the centre;
    /// - per intruder w = [P_x, P_y, V_x, V_y, d, Vref_x, Vref_y] (eq. 8): its position and
    ///   velocity in the frame, its distance, and the ownship's velocity relative to it;
    ///   with `learner` an eighth value, 1 for a learning aircraft.
    ///
    /// Each entry is divided by its scale from the experiment file. With
    /// `nearest_obstacles` / `nearest_intruders` = k below the count, the slots hold the k
    /// nearest (obstacles by centre, intruders by position), in their listed order; above
    /// it, the empty slots read as a hazard at rest [`ABSENT_SCALES`] position scales
    /// straight ahead. At k = the count (or absent) every hazard in listed order: the
    /// paper's layout, bit for bit.
    pub fn write(&self, x: &ObservationInput<'_>, out: &mut [f32]) {
        let frame = RobotFrame::new(x.position, x.goal, x.heading_dir);
        let dg = (x.goal - x.position).length();
        let v = frame.vector(x.velocity);
        let gs = self.goal_distance_scale_m as f32;
        let vs = self.velocity_scale_mps as f32;
        let mut k = 0;
        let mut push = |value: f32| {
            out[k] = value;
            k += 1;
        };
        push(dg / gs);
        push(v.x / vs);
        push(v.y / vs);
        if self.goal_vector {
            let g = frame.point(x.goal);
            push(g.x / gs);
            push(g.y / gs);
        }
        let ops = self.obstacle_position_scale_m as f32;
        let ods = self.obstacle_distance_scale_m as f32;
        let mut obstacle = |c: Vector| {
            let p = frame.point(c);
            push(p.y / ops);
            push(p.length() / ods);
        };
        let centers = x.obstacle_centers;
        let slots = self.nearest_obstacles.map_or(centers.len(), |k| k as usize);
        if slots == centers.len() {
            centers.iter().for_each(|&c| obstacle(c));
        } else {
            let far =
                frame.origin + frame.ex * (ABSENT_SCALES * self.obstacle_position_scale_m) as f32;
            for i in nearest(x.position, centers.len(), |i| centers[i], slots) {
                obstacle(i.map_or(far, |i| centers[i]));
            }
        }
        let ips = self.intruder_position_scale_m as f32;
        let ids = self.intruder_distance_scale_m as f32;
        let flags = x.learner;
        let mut intruder = |(ip, iv): (Vector, Vector), learner: bool| {
            let p = frame.point(ip);
            let vi = frame.vector(iv);
            let vref = frame.vector(x.velocity - iv);
            push(p.x / ips);
            push(p.y / ips);
            push(vi.x / vs);
            push(vi.y / vs);
            push(p.length() / ids); // value INTRUDER_DISTANCE of the slot
            push(vref.x / vs);
            push(vref.y / vs);
            if flags.is_some() {
                push(f32::from(u8::from(learner)));
            }
        };
        let is_learner =
            |i: usize| flags.is_some_and(|f| f.get(i).copied().flatten() == Some(Control::Learner));
        let all = x.intruders;
        let slots = self.nearest_intruders.map_or(all.len(), |k| k as usize);
        if slots == all.len() {
            all.iter()
                .enumerate()
                .for_each(|(j, &i)| intruder(i, is_learner(j)));
        } else {
            let far =
                frame.origin + frame.ex * (ABSENT_SCALES * self.intruder_position_scale_m) as f32;
            for i in nearest(x.position, all.len(), |i| all[i].0, slots) {
                match i {
                    Some(i) => intruder(all[i], is_learner(i)),
                    None => intruder((far, Vector::ZERO), false),
                }
            }
        }
        debug_assert_eq!(k, out.len(), "observation buffer length");
    }
}

/// Index of the position P_x within an intruder slot (P_y follows).
pub const INTRUDER_POSITION: usize = 0;
/// Index of Vref_x within an intruder slot (Vref_y follows): the ownship's velocity
/// relative to the intruder.
pub const INTRUDER_VREF: usize = 5;

/// Index of the distance d within an intruder slot (eq. 8's order, [`Observation::write`]):
/// what `algorithm.ppo.intruder_slots = "nearest_first"` sorts the slots by.
pub const INTRUDER_DISTANCE: usize = 4;

/// An empty slot reads as a hazard at rest this many of its position scales straight
/// ahead (towards the goal): as far as the scales' airspace reaches and beyond.
pub const ABSENT_SCALES: f64 = 4.0;

/// The `k` slots of `n` hazards: the indices of the k nearest to `from` (ties by index),
/// in listed order, then `None` for each empty slot when there are fewer than k.
fn nearest(
    from: Vector,
    n: usize,
    at: impl Fn(usize) -> Vector,
    k: usize,
) -> impl Iterator<Item = Option<usize>> {
    let mut order: Vec<usize> = (0..n).collect();
    if n > k {
        // The k smallest by (distance, index): a total order, so the selection is the
        // sorted prefix exactly.
        let d: Vec<f32> = (0..n).map(|i| (at(i) - from).length_squared()).collect();
        let key = |&a: &usize, &b: &usize| d[a].total_cmp(&d[b]).then(a.cmp(&b));
        if k > 0 {
            order.select_nth_unstable_by(k - 1, key);
        }
        order.truncate(k);
        order.sort_unstable();
    }
    let pad = k.saturating_sub(n);
    order
        .into_iter()
        .map(Some)
        .chain(std::iter::repeat_n(None, pad))
}
