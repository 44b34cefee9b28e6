//! Baselines' VecNormalize: running observation mean/variance and reward scaling by the
//! running std of the discounted return. Both are saved with the policy, and so are the
//! fixed stages the observation passes first (`slots.rs`, `closest_approach.rs`).

use serde::{Deserialize, Serialize};

use crate::agents::ppo::closest_approach::ClosestApproach;
use crate::agents::ppo::slots::{SlotLayout, SlotSort};
use crate::sim::Scenario;

/// Running mean and variance (Chan et al. parallel update), per component.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RunningMeanStd {
    /// Running mean per component.
    pub mean: Vec<f64>,
    /// Running variance per component.
    pub var: Vec<f64>,
    /// Samples seen (starts at a small ε, as Baselines).
    pub count: f64,
}

impl RunningMeanStd {
    /// Baselines starts with mean 0, var 1 and a pseudo-count of 1e-4.
    pub fn new(dim: usize) -> Self {
        RunningMeanStd {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
        }
    }

    /// Folds in a batch of `rows` (`rows.len()` a multiple of the dimension).
    pub fn update(&mut self, rows: &[f32]) {
        let d = self.mean.len();
        let n = rows.len() / d;
        if n == 0 {
            return;
        }
        let mut bmean = vec![0.0f64; d];
        for r in rows.chunks_exact(d) {
            for (m, &x) in bmean.iter_mut().zip(r) {
                *m += x as f64;
            }
        }
        bmean.iter_mut().for_each(|m| *m /= n as f64);
        let mut bvar = vec![0.0f64; d];
        for r in rows.chunks_exact(d) {
            for ((v, &x), &m) in bvar.iter_mut().zip(r).zip(&bmean) {
                *v += (x as f64 - m).powi(2);
            }
        }
        bvar.iter_mut().for_each(|v| *v /= n as f64);
        let bcount = n as f64;
        let total = self.count + bcount;
        for k in 0..d {
            let delta = bmean[k] - self.mean[k];
            let m_a = self.var[k] * self.count;
            let m_b = bvar[k] * bcount;
            let m2 = m_a + m_b + delta * delta * self.count * bcount / total;
            self.mean[k] += delta * bcount / total;
            self.var[k] = m2 / total;
        }
        self.count = total;
    }
}

/// Observation normaliser: `clip((x − mean) / √(var + 1e-8), ±clip)`, after the policy's
/// fixed stages on the intruder slots where it has them (`algorithm.ppo.intruder_slots`,
/// `intruder_features`): they are part of the policy, so they live with its statistics.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ObsNormalizer {
    /// Off: observations pass unchanged.
    pub enabled: bool,
    /// Normalised observations are clipped to ±this.
    pub clip: f64,
    /// Running statistics of the observations after the stages below.
    pub stats: RunningMeanStd,
    /// The intruder slots sorted (nearest or most urgent first) before anything else
    /// (absent: as observed, which is every checkpoint before the field).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sort: Option<SlotSort>,
    /// Then each slot's `Vref` replaced by its closest approach (absent: as observed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub closest_approach: Option<ClosestApproach>,
}

impl ObsNormalizer {
    /// A normaliser for `dim`-wide observations.
    pub fn new(dim: usize, enabled: bool, clip: f64) -> Self {
        ObsNormalizer {
            enabled,
            clip,
            stats: RunningMeanStd::new(dim),
            sort: None,
            closest_approach: None,
        }
    }

    /// This normaliser behind the intruder slots' sort `sort` and closest-approach stage
    /// `closest_approach` (in that order).
    pub fn behind(
        mut self,
        sort: Option<SlotSort>,
        closest_approach: Option<ClosestApproach>,
    ) -> Self {
        self.sort = sort;
        self.closest_approach = closest_approach;
        self
    }

    /// Whether the stages (a checkpoint's) find their slots in `exp`'s `dim`-wide
    /// observation where they were trained to: an error naming the stage's field otherwise.
    pub fn check_stages(&self, dim: usize, exp: &Scenario) -> Result<(), String> {
        let here = SlotLayout::of(exp);
        let stages = [
            self.sort.map(|s| (s.slots, s.fits(dim), "intruder_slots")),
            self.closest_approach
                .map(|c| (c.slots, c.fits(dim), "intruder_features")),
        ];
        for (slots, fits, field) in stages.into_iter().flatten() {
            if !fits || slots != here {
                return Err(format!(
                    "the policy's algorithm.ppo.{field} stage reads intruder slots {slots:?}, \
                     but `{}` lays them out as {here:?}",
                    exp.name
                ));
            }
        }
        Ok(())
    }

    /// The policy's fixed stages on raw `rows`, in place: the intruder slots sorted, then
    /// their closest approaches, where the policy has them.
    fn stages(&self, rows: &mut [f32]) {
        let d = self.stats.mean.len();
        if let Some(s) = self.sort {
            s.sort(rows, d);
        }
        if let Some(c) = self.closest_approach {
            c.apply(rows, d);
        }
    }

    /// The stages, then the normalisation, on raw `rows` in place (no statistics update).
    pub fn apply(&self, rows: &mut [f32]) {
        self.stages(rows);
        self.normalize(rows);
    }

    /// Normalises `rows` (through the stages already) in place.
    fn normalize(&self, rows: &mut [f32]) {
        if !self.enabled {
            return;
        }
        let d = self.stats.mean.len();
        let clip = self.clip as f32;
        for r in rows.chunks_exact_mut(d) {
            for ((x, &m), &v) in r.iter_mut().zip(&self.stats.mean).zip(&self.stats.var) {
                *x = ((*x as f64 - m) / (v + 1e-8).sqrt()) as f32;
                *x = x.clamp(-clip, clip);
            }
        }
    }

    /// [`ObsNormalizer::update_and_apply`] with the statistics taken over the rows marked
    /// `live` only (a multi-agent rollout's aircraft still flying); every row is normalised.
    pub fn update_and_apply_rows(&mut self, rows: &mut [f32], live: &[bool]) {
        self.stages(rows);
        if self.enabled {
            let d = self.stats.mean.len();
            let kept: Vec<f32> = rows
                .chunks_exact(d)
                .zip(live)
                .filter(|(_, l)| **l)
                .flat_map(|(r, _)| r.iter().copied())
                .collect();
            self.stats.update(&kept);
        }
        self.normalize(rows);
    }

    /// The stages on raw `rows` in place, the statistics updated with them, then normalised.
    pub fn update_and_apply(&mut self, rows: &mut [f32]) {
        self.stages(rows);
        if self.enabled {
            self.stats.update(rows);
        }
        self.normalize(rows);
    }
}

/// Reward scaler: divides rewards by the running std of the discounted return.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RewardScaler {
    /// Off: rewards pass unchanged.
    pub enabled: bool,
    /// Scaled rewards are clipped to ±this.
    pub clip: f64,
    /// Discount of the running return whose spread scales the rewards.
    pub gamma: f64,
    /// Running statistics of the discounted return.
    pub stats: RunningMeanStd,
    /// Discounted return of each environment's current episode.
    pub returns: Vec<f64>,
}

impl RewardScaler {
    /// A scaler for `num_envs` environments.
    pub fn new(num_envs: usize, enabled: bool, clip: f64, gamma: f64) -> Self {
        RewardScaler {
            enabled,
            clip,
            gamma,
            stats: RunningMeanStd::new(1),
            returns: vec![0.0; num_envs],
        }
    }

    /// [`RewardScaler::scale`] for the rows marked `acted` only (a multi-agent rollout's
    /// aircraft that flew the step): the others' returns and rewards stay as they are and
    /// take no part in the statistics.
    pub fn scale_rows(
        &mut self,
        rewards: &mut [f32],
        done: impl Fn(usize) -> bool,
        acted: &[bool],
    ) {
        if !self.enabled {
            return;
        }
        for ((ret, &r), &a) in self.returns.iter_mut().zip(rewards.iter()).zip(acted) {
            if a {
                *ret = *ret * self.gamma + r as f64;
            }
        }
        let rets: Vec<f32> = self
            .returns
            .iter()
            .zip(acted)
            .filter(|(_, a)| **a)
            .map(|(&x, _)| x as f32)
            .collect();
        self.stats.update(&rets);
        let std = (self.stats.var[0] + 1e-8).sqrt();
        let clip = self.clip as f32;
        for (i, r) in rewards.iter_mut().enumerate() {
            if !acted[i] {
                continue;
            }
            *r = ((*r as f64 / std) as f32).clamp(-clip, clip);
            if done(i) {
                self.returns[i] = 0.0;
            }
        }
    }

    /// Scales one step's rewards in place; `done[i]` resets environment `i`'s return.
    pub fn scale(&mut self, rewards: &mut [f32], done: impl Fn(usize) -> bool) {
        if !self.enabled {
            return;
        }
        for (ret, &r) in self.returns.iter_mut().zip(rewards.iter()) {
            *ret = *ret * self.gamma + r as f64;
        }
        let rets: Vec<f32> = self.returns.iter().map(|&x| x as f32).collect();
        self.stats.update(&rets);
        let std = (self.stats.var[0] + 1e-8).sqrt();
        let clip = self.clip as f32;
        for (i, r) in rewards.iter_mut().enumerate() {
            *r = ((*r as f64 / std) as f32).clamp(-clip, clip);
            if done(i) {
                self.returns[i] = 0.0;
            }
        }
    }
}
