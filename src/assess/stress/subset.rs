//! Subset simulation (Au & Beck, "Estimation of small failure probabilities in high
//! dimensions by subset simulation", Probabilistic Engineering Mechanics 16, 2001): the
//! failure event `miss ≤ 0` is reached through nested events `miss ≤ b_1 > b_2 > … > 0`,
//! each level's threshold the `p₀`-quantile of the previous level's samples, so
//! `P(fail) = p₀^(m−1) · P(fail | miss ≤ b_(m−1))` is a product of probabilities that are
//! not rare. The samples of each level are Markov chains started at the previous level's
//! `p₀·N` nearest-failing samples, moved with the preconditioned Crank–Nicolson proposal
//! `z' = ρ·z + √(1 − ρ²)·ξ` (Cotter, Roberts, Stuart & White, Statistical Science 28,
//! 2013), which leaves the standard normal invariant in any dimension — here an episode's
//! every step's draws — and is accepted when it stays below the level.
//!
//! The search climbs the miss distance without a parametric proposal, so it follows the
//! failure region wherever it bends, and it needs about `N·(1 − p₀)·log(1/P)/log(1/p₀)`
//! episodes to reach a failure of probability `P`. The estimate's coefficient of variation
//! is Au & Beck's (their eqs. 27–29: each level's binomial variance inflated by the
//! correlation of its chains' indicators); the interval is log-normal with it.

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

use crate::assess::stress::{Failure, Simulator};

use crate::assess::stats::Z_95;

/// The method's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubsetSettings {
    /// Samples per level (N).
    pub per_level: usize,
    /// The conditional probability each level aims at (p₀): the fraction of a level's
    /// samples that seed the next.
    pub level_probability: f64,
    /// The proposal's correlation ρ (0: independent draws; near 1: small moves).
    pub correlation: f64,
    /// Levels at most (the estimate is then 0 with no upper bound).
    pub max_levels: usize,
    /// Steps at most per episode (draws are kept for this many).
    pub max_steps: usize,
    /// Seed of the draws.
    pub seed: u64,
}

impl Default for SubsetSettings {
    /// N = 100 (on `moving_stochastic` twice as quick to a first failure as 200, with a
    /// coarser estimate), p₀ = 0.1, ρ = 0.8 (Papaioannou et al. 2015 find 0.8–0.9 efficient), at
    /// most 12 levels (down to about 10⁻¹²), 450 steps (the paper's episode cap), seed 0.
    fn default() -> Self {
        SubsetSettings {
            per_level: 100,
            level_probability: 0.1,
            correlation: 0.8,
            max_levels: 12,
            max_steps: 450,
            seed: 0,
        }
    }
}

/// The estimate and what the search saw.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SubsetEstimate {
    /// P̂(failure) under the nominal model (0 when the last level held no failure).
    pub probability: f64,
    /// Lower end of its 95 % interval (log-normal with the coefficient of variation).
    pub lower: f64,
    /// Upper end (`None` when no failure was reached).
    pub upper: Option<f64>,
    /// The estimate's coefficient of variation (Au & Beck's, chains' correlation included).
    pub cov: f64,
    /// Each level's threshold on the miss distance (the last ≤ 0 once failures are reached).
    pub levels: Vec<f64>,
    /// Every episode simulated.
    pub episodes: u64,
    /// The first failing episode (1-based), if any.
    pub first_failure_at: Option<u64>,
    /// The most likely failure among all episodes.
    pub most_likely: Option<Failure>,
}

#[derive(Clone)]
struct Sample {
    z: Vec<f64>,
    miss: f64,
    log_l: f64,
    steps: usize,
}

/// Flies one episode of `sim` with the draws `z` (the reset's, then every step's).
fn fly<S: Simulator>(sim: &mut S, z: Vec<f64>, max_steps: usize) -> Sample {
    let (d, r) = (sim.draws_per_step(), sim.reset_draws());
    let mut state = sim.start(&z[..r]);
    let (mut log_l, mut steps) = (sim.reset_log_density(&z[..r]), 0);
    for t in 0..max_steps {
        let zt = &z[r + t * d..r + (t + 1) * d];
        log_l += sim.log_density(zt);
        steps += 1;
        if sim.step(&mut state, zt) {
            break;
        }
    }
    Sample {
        miss: sim.miss(&state),
        z,
        log_l,
        steps,
    }
}

/// Runs subset simulation on `sim` (module doc).
pub fn estimate<S: Simulator>(sim: &mut S, s: &SubsetSettings) -> SubsetEstimate {
    let mut rng = Pcg64Mcg::seed_from_u64(s.seed);
    let (d, r) = (sim.draws_per_step(), sim.reset_draws());
    let len = r + d * s.max_steps.max(1);
    let n = s.per_level.max(2);
    let seeds = ((s.level_probability * n as f64).round() as usize).clamp(1, n - 1);
    let chain_len = n.div_ceil(seeds);
    let rho = s.correlation.clamp(0.0, 0.999);
    let step = (1.0 - rho * rho).sqrt();
    let mut episodes = 0u64;
    let mut first_failure_at = None;
    let mut most_likely: Option<Failure> = None;
    let mut seen = |x: &Sample, episodes: u64, first: &mut Option<u64>| {
        if x.miss <= 0.0 {
            first.get_or_insert(episodes);
            if most_likely
                .as_ref()
                .is_none_or(|b| x.log_l > b.log_likelihood)
            {
                most_likely = Some(Failure {
                    reset: x.z[..r].to_vec(),
                    draws: x.z[r..r + x.steps * d].to_vec(),
                    log_likelihood: x.log_l,
                    miss: x.miss,
                    steps: x.steps,
                    found_after: episodes,
                });
            }
        }
    };
    // Level 0: plain draws from the model.
    let mut samples: Vec<Sample> = Vec::with_capacity(n);
    for _ in 0..n {
        let z: Vec<f64> = (0..len).map(|_| StandardNormal.sample(&mut rng)).collect();
        let x = fly(sim, z, s.max_steps);
        episodes += 1;
        seen(&x, episodes, &mut first_failure_at);
        samples.push(x);
    }
    // chains[c]: the indices of chain c's states in `samples` (level 0: none, i.i.d.).
    let mut chains: Vec<Vec<usize>> = Vec::new();
    let (mut log_p, mut cov_sq) = (0.0f64, 0.0f64);
    let mut levels = Vec::new();
    let mut reached = false;
    loop {
        let mut misses: Vec<f64> = samples.iter().map(|x| x.miss).collect();
        misses.sort_by(f64::total_cmp);
        let b = misses[seeds - 1].max(0.0);
        levels.push(b);
        let below: Vec<bool> = samples.iter().map(|x| x.miss <= b).collect();
        let p_j = below.iter().filter(|&&x| x).count() as f64 / samples.len() as f64;
        log_p += p_j.ln();
        cov_sq += level_cov_sq(p_j, samples.len(), &below, &chains);
        if b <= 0.0 {
            reached = true;
            break;
        }
        if levels.len() >= s.max_levels {
            break;
        }
        // Seeds: the `seeds` samples nearest failing (ties at the threshold by index).
        let mut order: Vec<usize> = (0..samples.len()).collect();
        order.sort_by(|&i, &j| samples[i].miss.total_cmp(&samples[j].miss).then(i.cmp(&j)));
        let mut next: Vec<Sample> = Vec::with_capacity(seeds * chain_len);
        chains = Vec::with_capacity(seeds);
        for &i in order.iter().take(seeds) {
            let mut cur = samples[i].clone();
            let mut chain = vec![next.len()];
            next.push(cur.clone());
            for _ in 1..chain_len {
                let z: Vec<f64> = cur
                    .z
                    .iter()
                    .map(|&v| {
                        let xi: f64 = StandardNormal.sample(&mut rng);
                        rho * v + step * xi
                    })
                    .collect();
                let x = fly(sim, z, s.max_steps);
                episodes += 1;
                seen(&x, episodes, &mut first_failure_at);
                if x.miss <= b {
                    cur = x;
                }
                chain.push(next.len());
                next.push(cur.clone());
            }
            chains.push(chain);
        }
        samples = next;
    }
    let probability = if reached { log_p.exp() } else { 0.0 };
    let cov = cov_sq.sqrt();
    let sigma_ln = (1.0 + cov_sq).ln().sqrt();
    SubsetEstimate {
        probability,
        lower: probability * (-Z_95 * sigma_ln).exp(),
        upper: reached.then(|| probability * (Z_95 * sigma_ln).exp()),
        cov,
        levels,
        episodes,
        first_failure_at,
        most_likely,
    }
}

/// One level's squared coefficient of variation (Au & Beck 2001, eqs. 27–29):
/// `(1 − p)/(N·p)·(1 + γ)`, `γ = 2·Σ_(k=1)^(L−1) (1 − k/L)·ρ(k)` with `ρ(k)` the lag-k
/// correlation of the indicators along the chains of length L (γ = 0 for i.i.d. samples).
fn level_cov_sq(p: f64, n: usize, below: &[bool], chains: &[Vec<usize>]) -> f64 {
    if p <= 0.0 {
        return 0.0;
    }
    let base = (1.0 - p) / (n as f64 * p);
    let Some(len) = chains.iter().map(Vec::len).max() else {
        return base;
    };
    let r0 = p * (1.0 - p);
    if r0 <= 0.0 {
        return base;
    }
    let mut gamma = 0.0;
    for k in 1..len {
        let (mut sum, mut count) = (0.0, 0usize);
        for c in chains {
            for l in 0..c.len().saturating_sub(k) {
                sum += f64::from(u8::from(below[c[l]] && below[c[l + k]]));
                count += 1;
            }
        }
        if count == 0 {
            break;
        }
        let rho_k = (sum / count as f64 - p * p) / r0;
        gamma += 2.0 * (1.0 - k as f64 / len as f64) * rho_k;
    }
    base * (1.0 + gamma.max(0.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assess::stress::log_phi;
    use crate::assess::stress::toy::Walk;

    /// P(x_T ≥ b) for a walk of T = 16 standard normal steps with b = 14: 1 − Φ(3.5) =
    /// 2.326e-4 (plain Monte Carlo needs about 4,300 episodes per failure). Over 20 seeds
    /// the estimate's mean is within 15 % of the truth, its interval holds the truth on
    /// most seeds, and every run reaches a failure within a tenth of Monte Carlo's episodes.
    #[test]
    fn the_estimate_is_unbiased_on_a_known_tail_and_fails_early() {
        let truth = 2.326_291_7e-4;
        let (mut inside, mut sum) = (0, 0.0);
        let runs = 20;
        for seed in 0..runs {
            let mut walk = Walk {
                steps: 16,
                start_sd: 0.0,
                scale: 1.0,
                barrier: 14.0,
                band: None,
            };
            let e = estimate(
                &mut walk,
                &SubsetSettings {
                    per_level: 500,
                    max_steps: 16,
                    seed,
                    ..SubsetSettings::default()
                },
            );
            assert_eq!(e.levels.len(), 4, "{:?}", e.levels);
            inside += usize::from(e.lower <= truth && truth <= e.upper.unwrap());
            sum += e.probability;
            let best = e.most_likely.unwrap();
            assert_eq!(best.draws.len(), 16);
            assert!((best.log_likelihood - log_phi(&best.draws)).abs() < 1e-9);
            // The most likely failure puts b/T on every step: −20.83.
            assert!(best.log_likelihood < -20.83, "{best:?}");
        }
        let mean = sum / runs as f64;
        assert!(
            (mean / truth - 1.0).abs() < 0.15,
            "mean {mean}, truth {truth}"
        );
        assert!(inside >= 16, "{inside} of {runs} intervals hold the truth");
        // At the default 100 episodes a level, a failure comes within a tenth of the
        // episodes plain Monte Carlo needs per failure (4,300).
        let early = (0..runs)
            .filter(|&seed| {
                let mut walk = Walk {
                    steps: 16,
                    start_sd: 0.0,
                    scale: 1.0,
                    barrier: 14.0,
                    band: None,
                };
                let e = estimate(
                    &mut walk,
                    &SubsetSettings {
                        max_steps: 16,
                        seed,
                        ..SubsetSettings::default()
                    },
                );
                e.first_failure_at.is_some_and(|k| k < 430)
            })
            .count();
        assert!(
            early >= 18,
            "{early} of {runs} runs failed within 430 episodes"
        );
    }

    /// With a reset draw: the walk starts at `x_0 = 3·z_0`, so `x_T ~ N(0, 9 + 16)` and
    /// P(x_T ≥ 17.5) = 1 − Φ(3.5) again. The estimate holds, the failures carry their reset
    /// draw, and its density (a normal of σ 3) is in their log-likelihood.
    #[test]
    fn reset_draws_are_searched_with_their_density() {
        let truth = 2.326_291_7e-4;
        let (mut sum, runs) = (0.0, 20);
        for seed in 0..runs {
            let mut walk = Walk {
                steps: 16,
                start_sd: 3.0,
                scale: 1.0,
                barrier: 17.5,
                band: None,
            };
            let e = estimate(
                &mut walk,
                &SubsetSettings {
                    per_level: 500,
                    max_steps: 16,
                    seed,
                    ..SubsetSettings::default()
                },
            );
            sum += e.probability;
            let best = e.most_likely.unwrap();
            assert_eq!(best.reset.len(), 1);
            let want = log_phi(&best.reset) - 3.0f64.ln() + log_phi(&best.draws);
            assert!((best.log_likelihood - want).abs() < 1e-9, "{best:?}");
        }
        let mean = sum / runs as f64;
        assert!(
            (mean / truth - 1.0).abs() < 0.15,
            "mean {mean}, truth {truth}"
        );
    }

    /// A planted failure — step 3's draw in [2.0, 2.1), 0.49 % per episode — is found, and
    /// the failure's log-likelihood is that of its own draws.
    #[test]
    fn it_finds_a_planted_failure() {
        let mut walk = Walk {
            steps: 8,
            start_sd: 0.0,
            scale: 1.0,
            barrier: f64::INFINITY,
            band: Some((3, 2.0, 2.1)),
        };
        let e = estimate(
            &mut walk,
            &SubsetSettings {
                max_steps: 8,
                seed: 3,
                ..SubsetSettings::default()
            },
        );
        let f = e.most_likely.expect("a failure");
        assert!(f.draws[3] >= 2.0 && f.draws[3] < 2.1, "{f:?}");
        assert_eq!((f.steps, f.draws.len()), (4, 4));
        assert!((f.log_likelihood - log_phi(&f.draws)).abs() < 1e-9);
        assert!(e.probability > 0.0 && e.upper.is_some());
    }
}
