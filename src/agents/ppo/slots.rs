//! How PPO's policy reads the intruder slots (`algorithm.ppo.intruder_slots`): as the
//! observation lists them (the paper's), or sorted nearest first before the normaliser and
//! the networks. Sorted, a slot no longer stands for one entry of the experiment file (its
//! spawn box and headings) but for "the nearest intruder", "the second nearest", …, so the
//! policy is the same function of the airspace whatever order its intruders are listed in —
//! a fixed, permutation-invariant first layer in front of the plain MLP (the sort of Everett
//! et al. 2018, GA3C-CADRL, which feeds agents by distance), and the MLP's fast path trains it
//! unchanged. The sort is part of the policy: checkpoints keep it (in the normaliser's
//! state), so a sorted policy sorts on any experiment of its layout, the paper case included.

use serde::{Deserialize, Serialize};

use crate::sim::Scenario;
use crate::sim::observation::INTRUDER_DISTANCE;

/// How the policy reads the intruder slots.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IntruderSlots {
    /// As the observation lists them (the paper's: slot i is the file's i-th intruder entry).
    #[default]
    Observed,
    /// Sorted by distance, nearest first, before the normaliser (ties keep their order).
    NearestFirst,
}

impl IntruderSlots {
    /// Every choice, as the file names it.
    pub const NAMES: &'static [&'static str] = &["observed", "nearest_first"];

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

    /// Sorts the slots of every `dim`-wide row of `rows` in place by their distance value
    /// ([`INTRUDER_DISTANCE`]), nearest first; equal distances keep their order (a stable
    /// insertion sort of a few slots). The slots must fit the rows.
    pub fn sort(&self, rows: &mut [f32], dim: usize) {
        let w = self.width;
        let mut order: Vec<usize> = Vec::with_capacity(self.count);
        let mut scratch: Vec<f32> = Vec::new();
        for row in rows.chunks_exact_mut(dim) {
            let slots = &mut row[self.span()];
            let key = |i: usize| slots[i * w + INTRUDER_DISTANCE];
            order.clear();
            order.extend(0..self.count);
            let mut sorted = true;
            for i in 1..self.count {
                let mut j = i;
                while j > 0 && key(order[j - 1]).total_cmp(&key(order[j])).is_gt() {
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

    const S: SlotLayout = SlotLayout {
        start: 2,
        width: 5,
        count: 3,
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
        assert!(S.fits(17, INTRUDER_DISTANCE) && !S.fits(16, INTRUDER_DISTANCE));
        assert!(
            !SlotLayout { width: 4, ..S }.fits(100, INTRUDER_DISTANCE),
            "a slot without a distance value"
        );
    }
}
