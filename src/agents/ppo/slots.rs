//! How PPO's policy reads the intruder slots (`algorithm.ppo.intruder_slots`): as the
//! observation lists them (the paper's), or sorted before the normaliser and the networks —
//! nearest first, or most urgent first (the soonest predicted loss of separation). Sorted, a
//! slot no longer stands for one entry of the experiment file (its spawn box and headings)
//! but for "the nearest intruder" (or "the most urgent"), "the second", …, so the policy is
//! the same function of the airspace whatever order its intruders are listed in — a fixed,
//! permutation-invariant first layer in front of the plain MLP (the sort of Everett et al.
//! 2018, GA3C-CADRL, which feeds agents by distance), and the MLP's fast path trains it
//! unchanged. The sort is part of the policy: checkpoints keep it (in the normaliser's
//! state), so a sorted policy sorts on any experiment of its layout, the paper case included.

use serde::{Deserialize, Serialize};

use crate::agents::ppo::closest_approach::HORIZON_S;
use crate::sim::Scenario;
use crate::sim::observation::{INTRUDER_DISTANCE, INTRUDER_POSITION, INTRUDER_VREF};

/// How the policy reads the intruder slots.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IntruderSlots {
    /// As the observation lists them (the paper's: slot i is the file's i-th intruder entry).
    #[default]
    Observed,
    /// Sorted by distance, nearest first, before the normaliser (ties keep their order).
    NearestFirst,
    /// Sorted by the predicted time to loss of separation, soonest first (those without
    /// one within [`HORIZON_S`] after them, nearest first): [`Urgency`].
    MostUrgentFirst,
}

impl IntruderSlots {
    /// Every choice, as the file names it.
    pub const NAMES: &'static [&'static str] = &["observed", "nearest_first", "most_urgent_first"];

    /// The name the file gives it.
    pub fn name(&self) -> &'static str {
        Self::NAMES[*self as usize]
    }

    /// Whether this sorts the slots.
    pub fn sorts(&self) -> bool {
        *self != IntruderSlots::Observed
    }

    /// Whether this is the default, `observed` (not written back to a resolved file).
    pub fn is_observed(&self) -> bool {
        *self == IntruderSlots::Observed
    }
}

/// Where the intruder slots lie in an observation row: what both of the policy's stages on
/// them (this sort, and `closest_approach.rs`) read, and what a checkpoint's stages must
/// find in the experiment it flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct SlotLayout {
    /// Index of the first slot's first value.
    pub start: usize,
    /// Values per slot.
    pub width: usize,
    /// Slots.
    pub count: usize,
}

impl SlotLayout {
    /// The intruder slots of `scenario`'s observation (`Scenario::intruder_slot_start`).
    pub fn of(scenario: &Scenario) -> SlotLayout {
        SlotLayout {
            start: scenario.intruder_slot_start(),
            width: scenario.intruder_slot_width(),
            count: scenario.intruder_slots(),
        }
    }

    /// The values of every slot of a row, in order.
    pub fn span(&self) -> std::ops::Range<usize> {
        self.start..self.start + self.width * self.count
    }

    /// Whether the slots fit a `dim`-wide row and hold value `index` of each.
    pub fn fits(&self, dim: usize, index: usize) -> bool {
        self.width > index && self.span().end <= dim
    }
}

/// The sort stage of a policy: its slots, and its key — the distance value, or the urgency.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SlotSort {
    /// The slots sorted.
    #[serde(flatten)]
    pub slots: SlotLayout,
    /// Sorted most urgent first (absent: nearest first, as every checkpoint before the key).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub urgency: Option<Urgency>,
}

/// What "most urgent" means: the time until the separation is lost if the ownship and the
/// intruder keep flying as they do, read from the slot's position and `Vref`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Urgency {
    /// The separation whose loss is predicted (m): `safety.separation_m`.
    pub separation_m: f64,
    /// The scale of the slot's position (m): `observation.intruder_position_scale_m`.
    pub position_scale_m: f64,
    /// The scale of `Vref` (m/s): `observation.velocity_scale_mps`.
    pub velocity_scale_mps: f64,
    /// Losses predicted later than this (s) count as none ([`HORIZON_S`] when trained).
    pub horizon_s: f64,
}

impl Urgency {
    /// The time (s) until the separation is lost: with the intruder at r (m) and the ownship
    /// moving at u relative to it (m/s), the least t ≥ 0 with |r − u·t| = separation, the
    /// smaller root of (u·u)t² − 2(r·u)t + (r·r − s²) = 0, written c / (b + √(b² − ac)) to keep
    /// it exact when the roots are far apart; 0 when already inside, ∞ when never (diverging,
    /// at rest relative to it, or missing by more than the separation). In f64 from the f32
    /// values.
    pub fn time_to_loss(&self, slot: &[f32]) -> f64 {
        let (ps, vs) = (self.position_scale_m, self.velocity_scale_mps);
        let rx = slot[INTRUDER_POSITION] as f64 * ps;
        let ry = slot[INTRUDER_POSITION + 1] as f64 * ps;
        let ux = slot[INTRUDER_VREF] as f64 * vs;
        let uy = slot[INTRUDER_VREF + 1] as f64 * vs;
        let c = rx * rx + ry * ry - self.separation_m * self.separation_m;
        if c <= 0.0 {
            return 0.0;
        }
        let (a, b) = (ux * ux + uy * uy, rx * ux + ry * uy);
        let disc = b * b - a * c;
        if a == 0.0 || b <= 0.0 || disc < 0.0 {
            return f64::INFINITY;
        }
        c / (b + disc.sqrt())
    }
}

impl SlotSort {
    /// The sort of `scenario`'s intruder slots, by `slots`' key (`None` when it does not sort).
    pub fn of(slots: IntruderSlots, scenario: &Scenario) -> Option<SlotSort> {
        let urgency = match slots {
            IntruderSlots::Observed => return None,
            IntruderSlots::NearestFirst => None,
            IntruderSlots::MostUrgentFirst => Some(Urgency {
                separation_m: scenario.safety.separation_m,
                position_scale_m: scenario.observation.intruder_position_scale_m,
                velocity_scale_mps: scenario.observation.velocity_scale_mps,
                horizon_s: HORIZON_S,
            }),
        };
        Some(SlotSort {
            slots: SlotLayout::of(scenario),
            urgency,
        })
    }

    /// Whether the slots fit a `dim`-wide row and hold the values the key reads, and the
    /// urgency's scales are usable.
    pub fn fits(&self, dim: usize) -> bool {
        match self.urgency {
            None => self.slots.fits(dim, INTRUDER_DISTANCE),
            Some(u) => {
                self.slots
                    .fits(dim, INTRUDER_DISTANCE.max(INTRUDER_VREF + 1))
                    && [
                        u.separation_m,
                        u.position_scale_m,
                        u.velocity_scale_mps,
                        u.horizon_s,
                    ]
                    .iter()
                    .all(|x| x.is_finite() && *x > 0.0)
            }
        }
    }

    /// A slot's sort key, compared in order: nearest first, the distance value
    /// ([`INTRUDER_DISTANCE`]) alone; most urgent first, the slots with a loss of separation
    /// within the horizon first by its time, then the rest by distance, with equal times
    /// nearest first.
    fn key(&self, slot: &[f32]) -> [f64; 3] {
        let d = slot[INTRUDER_DISTANCE] as f64;
        match self.urgency {
            None => [d, 0.0, 0.0],
            Some(u) => {
                let t = u.time_to_loss(slot);
                if t <= u.horizon_s {
                    [0.0, t, d]
                } else {
                    [1.0, d, 0.0]
                }
            }
        }
    }

    /// Sorts the slots of every `dim`-wide row of `rows` in place by their keys; equal keys
    /// keep their order (a stable insertion sort of a few slots). The slots must fit.
    pub fn sort(&self, rows: &mut [f32], dim: usize) {
        let (w, n) = (self.slots.width, self.slots.count);
        let mut order: Vec<usize> = Vec::with_capacity(n);
        let mut keys: Vec<[f64; 3]> = Vec::with_capacity(n);
        let mut scratch: Vec<f32> = Vec::new();
        let after = |a: &[f64; 3], b: &[f64; 3]| {
            a.iter()
                .zip(b)
                .map(|(x, y)| x.total_cmp(y))
                .find(|o| o.is_ne())
                .is_some_and(|o| o.is_gt())
        };
        for row in rows.chunks_exact_mut(dim) {
            let slots = &mut row[self.slots.span()];
            keys.clear();
            keys.extend(slots.chunks_exact(w).map(|s| self.key(s)));
            order.clear();
            order.extend(0..n);
            let mut sorted = true;
            for i in 1..n {
                let mut j = i;
                while j > 0 && after(&keys[order[j - 1]], &keys[order[j]]) {
                    order.swap(j - 1, j);
                    j -= 1;
                    sorted = false;
                }
            }
            if sorted {
                continue;
            }
            scratch.clear();
            scratch.extend_from_slice(slots);
            for (to, &from) in order.iter().enumerate() {
                slots[to * w..(to + 1) * w].copy_from_slice(&scratch[from * w..(from + 1) * w]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A row of two s0 values and three 5-wide slots `[tag, tag + ½, 0, 0, distance]`,
    /// slot i tagged `tags[i]` at distance `d[i]`.
    fn row(tags: [f32; 3], d: [f32; 3]) -> Vec<f32> {
        let mut r = vec![9.0, 8.0];
        for (&tag, &x) in tags.iter().zip(&d) {
            r.extend([tag, tag + 0.5, 0.0, 0.0, x]);
        }
        r
    }

    const S: SlotSort = SlotSort {
        slots: SlotLayout {
            start: 2,
            width: 5,
            count: 3,
        },
        urgency: None,
    };

    #[test]
    fn slots_come_nearest_first_with_ties_in_their_order_and_the_rest_untouched() {
        assert_eq!(
            INTRUDER_DISTANCE, 4,
            "the rows put the distance at value 4 of a slot"
        );
        let mut rows = [
            row([0.0, 1.0, 2.0], [3.0, 1.0, 2.0]),
            row([0.0, 1.0, 2.0], [1.0, 1.0, 0.5]),
        ]
        .concat();
        S.sort(&mut rows, 17);
        assert_eq!(rows[..17], row([1.0, 2.0, 0.0], [1.0, 2.0, 3.0]));
        assert_eq!(
            rows[17..],
            row([2.0, 0.0, 1.0], [0.5, 1.0, 1.0]),
            "a tie keeps its order"
        );
        // Already sorted: unchanged, bit for bit.
        let mut same = row([0.0, 1.0, 2.0], [0.5, 1.0, 1.0]);
        let before = same.clone();
        S.sort(&mut same, 17);
        assert_eq!(same, before);
        // Every listed order of the same three intruders sorts to the same row.
        let (tags, d) = ([0.0, 1.0, 2.0], [3.0, 1.0, 2.0]);
        for p in [
            [0, 1, 2],
            [0, 2, 1],
            [1, 0, 2],
            [1, 2, 0],
            [2, 0, 1],
            [2, 1, 0],
        ] {
            let mut r = row(p.map(|i| tags[i]), p.map(|i| d[i]));
            S.sort(&mut r, 17);
            assert_eq!(r, row([1.0, 2.0, 0.0], [1.0, 2.0, 3.0]), "order {p:?}");
        }
        assert!(S.fits(17) && !S.fits(16));
        assert!(
            !SlotLayout {
                width: 4,
                ..S.slots
            }
            .fits(100, INTRUDER_DISTANCE),
            "a slot without a distance value"
        );
    }

    #[test]
    fn every_name_reads_as_its_choice() {
        for name in IntruderSlots::NAMES {
            let v: IntruderSlots = serde_json::from_str(&format!("\"{name}\"")).unwrap();
            assert_eq!(v.name(), *name);
            assert_eq!(v.sorts(), *name != "observed");
        }
    }

    /// The urgency at scales 2000 m and 40 m/s, separation 150 m, horizon 120 s.
    const URGENCY: Urgency = Urgency {
        separation_m: 150.0,
        position_scale_m: 2000.0,
        velocity_scale_mps: 40.0,
        horizon_s: 120.0,
    };

    /// A 7-wide slot (eq. 8's order) with the intruder at `r` (m), the ownship moving at `u`
    /// relative to it (m/s), the distance over 150 m; the intruder's own velocity is tagged `tag`.
    fn slot(tag: f32, r: [f64; 2], u: [f64; 2]) -> Vec<f32> {
        vec![
            (r[0] / 2000.0) as f32,
            (r[1] / 2000.0) as f32,
            tag,
            0.0,
            (r[0].hypot(r[1]) / 150.0) as f32,
            (u[0] / 40.0) as f32,
            (u[1] / 40.0) as f32,
        ]
    }

    #[test]
    fn the_time_to_loss_of_separation_matches_closed_forms() {
        assert_eq!(INTRUDER_POSITION, 0);
        assert_eq!(INTRUDER_VREF, 5);
        let t = |r, u| URGENCY.time_to_loss(&slot(0.0, r, u));
        let close = |a: f64, b: f64| (a - b).abs() < 1e-3;
        // Head-on, closing at 40 m/s from 1,000 m: 850 m to go.
        assert!(close(t([1000.0, 0.0], [40.0, 0.0]), 850.0 / 40.0));
        // Offset 100 m: the separation is lost at 1000 − 40t = √(150² − 100²).
        let offset = (1000.0 - (150.0f64 * 150.0 - 100.0 * 100.0).sqrt()) / 40.0;
        assert!(close(t([1000.0, 100.0], [40.0, 0.0]), offset), "{offset}");
        // Oblique: from (600, 800) along −(3, 4)/5 at 25 m/s, 850 m to go.
        assert!(close(t([600.0, 800.0], [15.0, 20.0]), 850.0 / 25.0));
        // Already inside.
        assert_eq!(t([100.0, 50.0], [40.0, 0.0]), 0.0);
        // Never: diverging, at rest relative to it, abeam and passing 200 m off.
        assert_eq!(t([1000.0, 0.0], [-10.0, 0.0]), f64::INFINITY);
        assert_eq!(t([1000.0, 0.0], [0.0, 0.0]), f64::INFINITY);
        assert_eq!(t([0.0, 400.0], [40.0, 0.0]), f64::INFINITY);
        assert_eq!(t([1000.0, 200.0], [40.0, 0.0]), f64::INFINITY);
    }

    #[test]
    fn most_urgent_first_puts_the_soonest_loss_first_then_the_rest_nearest_first() {
        let sort = SlotSort {
            slots: SlotLayout {
                start: 1,
                width: 7,
                count: 4,
            },
            urgency: Some(URGENCY),
        };
        // a: 1,500 m off, head-on at 70 m/s (loss in 19.3 s); b: 500 m off, diverging;
        // c: 800 m off, closing at 20 m/s (loss in 32.5 s); d: 3,000 m off, closing at 10 m/s
        // (loss in 285 s: beyond the horizon, so sorted by distance among the rest).
        let slots = [
            slot(1.0, [1500.0, 0.0], [70.0, 0.0]),
            slot(2.0, [0.0, 500.0], [0.0, -5.0]),
            slot(3.0, [0.0, -800.0], [0.0, -20.0]),
            slot(4.0, [-3000.0, 0.0], [-10.0, 0.0]),
        ];
        let row = |order: [usize; 4]| {
            let mut r = vec![9.0];
            for i in order {
                r.extend_from_slice(&slots[i]);
            }
            r
        };
        let want = row([0, 2, 1, 3]);
        for p in [[0, 1, 2, 3], [3, 2, 1, 0], [1, 3, 0, 2], [2, 0, 3, 1]] {
            let mut r = row(p);
            sort.sort(&mut r, 29);
            assert_eq!(r, want, "order {p:?}");
        }
        // Nearest first, the same slots come b, c, a, d.
        let mut r = row([0, 1, 2, 3]);
        SlotSort {
            urgency: None,
            ..sort
        }
        .sort(&mut r, 29);
        assert_eq!(r, row([1, 2, 0, 3]));
        // Two slots already inside the separation: the nearer first.
        let inside = [
            slot(5.0, [120.0, 0.0], [0.0, 0.0]),
            slot(6.0, [60.0, 0.0], [0.0, 0.0]),
        ];
        let two = SlotSort {
            slots: SlotLayout {
                count: 2,
                ..sort.slots
            },
            ..sort
        };
        let mut r = [vec![9.0], inside.concat()].concat();
        two.sort(&mut r, 15);
        assert_eq!(
            r,
            [vec![9.0], inside[1].clone(), inside[0].clone()].concat()
        );
        assert!(sort.fits(29) && !sort.fits(28));
        assert!(
            !SlotSort {
                urgency: Some(Urgency {
                    separation_m: 0.0,
                    ..URGENCY
                }),
                ..sort
            }
            .fits(29),
            "a zero separation"
        );
    }
}
