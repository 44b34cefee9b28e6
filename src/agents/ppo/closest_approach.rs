//! The closest point of approach as PPO's policy may read it (`algorithm.ppo.intruder_features
//! = "closest_approach"`): in each intruder slot, the ownship's velocity relative to the
//! intruder (`Vref`, eq. 8's last two values) is replaced by the time and the miss distance
//! of the closest approach if both kept flying as they do. Nothing is lost — `Vref` is the
//! ownship's velocity (in s0) minus the intruder's (in the slot) — but the geometry a
//! velocity-obstacle planner computes is handed to the network instead of left for it to
//! learn. Like the sort (`slots.rs`) it is a fixed first layer of the policy: the
//! observation keeps its layout and width, checkpoints keep the stage (in the normaliser's
//! state), and it applies in training, evaluation and export alike.

use serde::{Deserialize, Serialize};

use crate::agents::ppo::slots::SlotLayout;
use crate::sim::Scenario;
use crate::sim::observation::{INTRUDER_POSITION, INTRUDER_VREF};

/// What the policy reads in an intruder slot's last two values.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IntruderFeatures {
    /// The observation's own: the ownship's velocity relative to the intruder (the paper's).
    #[default]
    Observed,
    /// The closest point of approach: its time (over [`HORIZON_S`]) and miss distance.
    ClosestApproach,
}

impl IntruderFeatures {
    /// Every choice, as the file names it.
    pub const NAMES: &'static [&'static str] = &["observed", "closest_approach"];

    /// Whether this is the default, `observed` (not written back to a resolved file).
    pub fn is_observed(&self) -> bool {
        *self == IntruderFeatures::Observed
    }
}

/// Closest approaches further ahead than this count as at this time (s): a look-ahead as
/// long as the conflicts a policy can still act on, and a bound for far, slow encounters.
pub const HORIZON_S: f64 = 120.0;

/// Where the intruder slots lie, and the observation's scales that turn them into metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClosestApproach {
    /// The slots it rewrites.
    #[serde(flatten)]
    pub slots: SlotLayout,
    /// The scale of the slot's position (m): `observation.intruder_position_scale_m`.
    pub position_scale_m: f64,
    /// The scale of `Vref` (m/s): `observation.velocity_scale_mps`.
    pub velocity_scale_mps: f64,
    /// The look-ahead (s), [`HORIZON_S`] when trained.
    pub horizon_s: f64,
}

impl ClosestApproach {
    /// The stage for `scenario`'s intruder slots and scales.
    pub fn of(scenario: &Scenario) -> ClosestApproach {
        ClosestApproach {
            slots: SlotLayout::of(scenario),
            position_scale_m: scenario.observation.intruder_position_scale_m,
            velocity_scale_mps: scenario.observation.velocity_scale_mps,
            horizon_s: HORIZON_S,
        }
    }

    /// Rewrites every slot of every `dim`-wide row of `rows` in place: with the intruder at
    /// r (m, the slot's position) and the ownship moving at u relative to it (m/s, `Vref`),
    /// the separation at time t is |r − u·t|, least at t* = clamp(r·u / |u|², 0, horizon)
    /// (0 when u is 0); the slot's last two values become t* / horizon and
    /// |r − u·t*| / position scale. Computed in f64 from the f32 values, rounded once.
    pub fn apply(&self, rows: &mut [f32], dim: usize) {
        let (ps, vs, h) = (
            self.position_scale_m,
            self.velocity_scale_mps,
            self.horizon_s,
        );
        for row in rows.chunks_exact_mut(dim) {
            for slot in row[self.slots.span()].chunks_exact_mut(self.slots.width) {
                let rx = slot[INTRUDER_POSITION] as f64 * ps;
                let ry = slot[INTRUDER_POSITION + 1] as f64 * ps;
                let ux = slot[INTRUDER_VREF] as f64 * vs;
                let uy = slot[INTRUDER_VREF + 1] as f64 * vs;
                let uu = ux * ux + uy * uy;
                let t = if uu > 0.0 {
                    ((rx * ux + ry * uy) / uu).clamp(0.0, h)
                } else {
                    0.0
                };
                let (mx, my) = (rx - ux * t, ry - uy * t);
                slot[INTRUDER_VREF] = (t / h) as f32;
                slot[INTRUDER_VREF + 1] = ((mx * mx + my * my).sqrt() / ps) as f32;
            }
        }
    }

    /// Whether the slots fit a `dim`-wide row and the scales are usable.
    pub fn fits(&self, dim: usize) -> bool {
        self.slots.fits(dim, INTRUDER_VREF + 1)
            && [
                self.position_scale_m,
                self.velocity_scale_mps,
                self.horizon_s,
            ]
            .iter()
            .all(|x| x.is_finite() && *x > 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One row: two s0 values, then one 7-wide slot with the intruder at `r` (m) and the
    /// ownship moving at `u` (m/s) relative to it, at scales 2000 m and 40 m/s.
    fn row(r: [f64; 2], u: [f64; 2]) -> Vec<f32> {
        let (ps, vs) = (2000.0, 40.0);
        vec![
            9.0,
            8.0,
            (r[0] / ps) as f32,
            (r[1] / ps) as f32,
            0.25,
            -0.5,
            0.7,
            (u[0] / vs) as f32,
            (u[1] / vs) as f32,
        ]
    }

    const STAGE: ClosestApproach = ClosestApproach {
        slots: SlotLayout {
            start: 2,
            width: 7,
            count: 1,
        },
        position_scale_m: 2000.0,
        velocity_scale_mps: 40.0,
        horizon_s: 120.0,
    };

    /// (t* in s, miss distance in m) as the stage writes them for `r`, `u`.
    fn cpa(r: [f64; 2], u: [f64; 2]) -> (f64, f64) {
        let mut x = row(r, u);
        STAGE.apply(&mut x, 9);
        assert_eq!(
            &x[..7],
            &row(r, u)[..7],
            "s0 and the slot's first five stay"
        );
        (x[7] as f64 * 120.0, x[8] as f64 * 2000.0)
    }

    #[test]
    fn the_closest_approach_against_closed_forms() {
        let near = |a: (f64, f64), b: (f64, f64)| {
            assert!(
                (a.0 - b.0).abs() < 1e-3 && (a.1 - b.1).abs() < 1e-2,
                "{a:?} ≠ {b:?}"
            );
        };
        // Head on: 1000 m apart, closing at 40 m/s — met in 25 s, no miss distance.
        near(cpa([1000.0, 0.0], [40.0, 0.0]), (25.0, 0.0));
        // Crossing 500 m abeam: the same 25 s, 500 m at the closest.
        near(cpa([1000.0, 500.0], [40.0, 0.0]), (25.0, 500.0));
        // Oblique: r = (600, 800), u = (30, 0): t* = 600·30 / 900 = 20 s, miss 800 m.
        near(cpa([600.0, 800.0], [30.0, 0.0]), (20.0, 800.0));
        // Diverging: the closest is now.
        near(cpa([1000.0, 0.0], [-40.0, 0.0]), (0.0, 1000.0));
        // At rest relative to each other: now, at the present distance (3-4-5).
        near(cpa([300.0, 400.0], [0.0, 0.0]), (0.0, 500.0));
        // Beyond the horizon: 10 km closing at 20 m/s (500 s) reads as 120 s, 7,600 m.
        near(cpa([10000.0, 0.0], [20.0, 0.0]), (120.0, 7600.0));
        assert!(STAGE.fits(9) && !STAGE.fits(8));
        assert!(
            !ClosestApproach {
                horizon_s: 0.0,
                ..STAGE
            }
            .fits(9)
        );
    }
}
