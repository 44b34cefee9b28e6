//! Repeated draws of a test protocol: the same episodes' structure (the 160 starts, 500
//! seeded scenarios) with fresh randomness — other intruder scenarios, other position
//! noise, other action samples. The paper reports one draw per case; its count is a sample
//! whose spread this measures (`workbench eval --draws N`).

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::agents::Policy;
use crate::experiment::Experiment;
use crate::protocol::runner::evaluate;
use crate::protocol::stats::{mean_sd, wilson_interval};
use crate::protocol::summary::Summary;
use crate::sim::scenario::{ActionMode, Protocol, Uncertainty};

/// Seed distance between two draws: draw `k` runs with `evaluation.seed + k·2⁴⁰`, so its
/// episodes' seeds (`+ i`, i below the episode count) never meet another draw's, and stay
/// far below the validation episodes' (`+ 2⁶²`).
pub const DRAW_SEED_STRIDE: u64 = 1 << 40;
/// Most draws one call runs (their seeds stay below the validation offset).
pub const MAX_DRAWS: usize = 4096;

/// Whether two draws of the protocol can differ: sampled actions, position noise,
/// intruders or drawn starts. A protocol of fixed starts flown with the mean action in a
/// noise-free static airspace gives the same episodes on every draw.
pub fn is_random(exp: &Experiment) -> bool {
    exp.scenario.evaluation.actions == ActionMode::Sampled
        || exp.scenario.uncertainty != Uncertainty::None
        || !exp.scenario.intruders.is_empty()
        || matches!(
            exp.scenario.evaluation.protocol,
            Protocol::SeededEpisodes { .. }
        )
}

/// The experiment with the seed of draw `k` (draw 0 is the test protocol itself).
pub fn redrawn(exp: &Experiment, k: usize) -> Experiment {
    let mut e = exp.clone();
    let scenario = std::sync::Arc::make_mut(&mut e.scenario);
    scenario.evaluation.seed = exp
        .scenario
        .evaluation
        .seed
        .wrapping_add(DRAW_SEED_STRIDE.wrapping_mul(k as u64));
    e
}

/// One draw's outcome.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
pub struct Draw {
    /// Its `evaluation.seed`.
    pub seed: u64,
    /// Successful episodes.
    pub successes: usize,
    /// Episodes with a conflict.
    pub conflict_episodes: usize,
}

/// `eval_draws.json`: the protocol run `draws.len()` times.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
pub struct Draws {
    /// Experiment name.
    pub experiment: String,
    /// Policy evaluated.
    pub policy: String,
    /// Episodes per draw.
    pub episodes: usize,
    /// The paper's count on one draw, where the experiment names it.
    pub paper_successes: Option<u32>,
    /// Every draw, the test protocol first.
    pub draws: Vec<Draw>,
    /// Mean and sample standard deviation of the successes per draw.
    pub mean: f64,
    /// See `mean`.
    pub sd: f64,
    /// Fewest and most successes of a draw.
    pub min: usize,
    /// See `min`.
    pub max: usize,
    /// Success rate of all draws' episodes pooled, and its Wilson 95 % interval.
    pub pooled_rate: f64,
    /// See `pooled_rate`.
    pub pooled_interval: [f64; 2],
    /// Draws with at least the paper's count.
    pub at_paper_level: Option<usize>,
}

/// Runs `n` (at least one) draws of `exp`'s protocol with `policy` ([`redrawn`]); the first summary
/// returned is the test protocol's own.
pub fn evaluate_draws(
    exp: &Arc<Experiment>,
    policy: &mut dyn Policy,
    n: usize,
    mut each: impl FnMut(usize, &Summary),
) -> (Draws, Summary, Vec<crate::protocol::Episode>) {
    let mut first = None;
    let mut draws = Vec::with_capacity(n);
    for k in 0..n.max(1) {
        let e = Arc::new(redrawn(exp, k));
        let (s, episodes) = evaluate(&e, policy);
        each(k, &s);
        draws.push(Draw {
            seed: e.scenario.evaluation.seed,
            successes: s.successes,
            conflict_episodes: s.conflict_episodes,
        });
        first.get_or_insert((s, episodes));
    }
    let (first, episodes) = first.expect("at least one draw");
    (
        summarise(exp, &first.policy, first.episodes, draws),
        first,
        episodes,
    )
}

/// The statistics of `draws` of `episodes` each.
pub fn summarise(exp: &Experiment, policy: &str, episodes: usize, draws: Vec<Draw>) -> Draws {
    let counts: Vec<f64> = draws.iter().map(|d| d.successes as f64).collect();
    let (mean, sd) = mean_sd(&counts);
    let total: usize = draws.iter().map(|d| d.successes).sum();
    let pooled = episodes * draws.len();
    let paper = exp
        .scenario
        .evaluation
        .paper_successes
        .filter(|&p| p as usize <= episodes);
    Draws {
        experiment: exp.scenario.name.clone(),
        policy: policy.to_string(),
        episodes,
        paper_successes: paper,
        mean,
        sd,
        min: draws.iter().map(|d| d.successes).min().unwrap_or(0),
        max: draws.iter().map(|d| d.successes).max().unwrap_or(0),
        pooled_rate: total as f64 / pooled.max(1) as f64,
        pooled_interval: wilson_interval(total, pooled),
        at_paper_level: paper.map(|p| draws.iter().filter(|d| d.successes >= p as usize).count()),
        draws,
    }
}

impl Draws {
    /// The lines `workbench eval --draws` prints.
    pub fn table(&self) -> String {
        let mut s = format!(
            "{} draws of {} episodes: successes {:.1} ± {:.1} ({}–{}); pooled {:.4} [{:.4}, {:.4}]",
            self.draws.len(),
            self.episodes,
            self.mean,
            self.sd,
            self.min,
            self.max,
            self.pooled_rate,
            self.pooled_interval[0],
            self.pooled_interval[1],
        );
        if let (Some(p), Some(k)) = (self.paper_successes, self.at_paper_level) {
            s += &format!(
                "; {k} / {} draws at the paper's {p} / {}",
                self.draws.len(),
                self.episodes
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_case(name: &str) -> Experiment {
        crate::experiment::load(name, std::path::Path::new("no-such-dir"), &[]).unwrap()
    }

    fn draw(successes: usize) -> Draw {
        Draw {
            seed: 0,
            successes,
            conflict_episodes: 0,
        }
    }

    #[test]
    fn statistics_of_hand_counted_draws() {
        let exp = paper_case("static_circle_noisy_position");
        let d = summarise(
            &exp,
            "p",
            160,
            vec![draw(159), draw(157), draw(160), draw(158)],
        );
        assert_eq!(d.mean, 158.5);
        // sample sd of 159, 157, 160, 158: sqrt(5/3)
        assert!((d.sd - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!((d.min, d.max), (157, 160));
        assert_eq!(d.pooled_rate, 634.0 / 640.0);
        assert_eq!(d.pooled_interval, wilson_interval(634, 640));
        assert_eq!(d.paper_successes, Some(159));
        assert_eq!(d.at_paper_level, Some(2));
        assert!(d.table().contains("158.5 ± 1.3 (157–160)"), "{}", d.table());
        assert!(d.table().contains("2 / 4 draws at the paper's 159 / 160"));
    }

    #[test]
    fn draws_have_disjoint_seeds_and_only_random_protocols_differ() {
        let exp = paper_case("moving_stochastic");
        assert_eq!(redrawn(&exp, 0), exp);
        let s1 = redrawn(&exp, 1).scenario.evaluation.seed;
        assert_eq!(s1, exp.scenario.evaluation.seed + (1 << 40));
        assert!(s1 > exp.scenario.evaluation.seed + 500);
        let last = redrawn(&exp, MAX_DRAWS - 1).scenario.evaluation.seed;
        assert!(
            last < exp.scenario.evaluation.seed + crate::protocol::episodes::VALIDATION_SEED_OFFSET
        );
        assert!(is_random(&exp));
        for name in ["static_circle_noisy_position", "moving_deterministic"] {
            assert!(is_random(&paper_case(name)), "{name}");
        }
        for name in ["static_circle", "static_rect", "static_circle_inflated"] {
            assert!(!is_random(&paper_case(name)), "{name}");
        }
    }
}
