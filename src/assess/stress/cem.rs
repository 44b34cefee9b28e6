//! The cross-entropy method for rare-event probabilities (Rubinstein & Kroese, *The
//! Cross-Entropy Method*, Springer 2004, ch. 3): a proposal that shifts the mean of the
//! standard-normal draws, `z ~ N(μ, 1)`, is fitted over iterations to the episodes nearest
//! failing, weighted by their likelihood ratio to the nominal model; then episodes from the
//! fitted proposal give the importance-sampling estimate `P̂ = (1/M) Σ w_i·1[fail_i]`,
//! `w = Π φ(z)/φ(z − μ) = exp(Σ (μ²/2 − μ z))`.
//!
//! The shift is one mean per draw component and block of [`CemSettings::block_steps`]
//! steps, not one per draw: fitted per draw, a few dozen elite episodes give every one of an
//! episode's thousands of means its own noise, the likelihood ratios degenerate (their log
//! spreads by the sum of the squared means) and the estimate with them — on
//! `moving_stochastic` per-draw means estimated 10⁻¹⁰⁶ where plain Monte Carlo saw 7 %.

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

use crate::assess::stress::{Failure, Simulator};

use crate::assess::stats::Z_95;

/// The method's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CemSettings {
    /// Episodes per fitting iteration.
    pub per_iteration: usize,
    /// The fraction of an iteration's episodes nearest failing that the proposal is fitted
    /// to (ρ).
    pub elite_fraction: f64,
    /// Fitting iterations at most (the fit stops once the elite episodes all fail).
    pub iterations: usize,
    /// Weight of the new fit against the previous proposal (α: μ ← α·μ_new + (1 − α)·μ).
    pub smoothing: f64,
    /// Episodes of the final estimate.
    pub final_samples: usize,
    /// The final estimate's share of episodes drawn from the model itself (α of the
    /// defensive mixture): it bounds every weight by 1/α.
    pub defensive: f64,
    /// Steps sharing one mean per draw component.
    pub block_steps: usize,
    /// Steps at most per episode.
    pub max_steps: usize,
    /// Seed of the draws.
    pub seed: u64,
}

impl Default for CemSettings {
    /// 500 episodes per iteration, ρ = 0.1, at most 10 iterations, α = 0.7, 2,000 final
    /// episodes of which a fifth from the model, blocks of 25 steps, 10,000 steps, seed 0.
    fn default() -> Self {
        CemSettings {
            per_iteration: 500,
            elite_fraction: 0.1,
            iterations: 10,
            smoothing: 0.7,
            final_samples: 2000,
            defensive: 0.2,
            block_steps: 25,
            max_steps: 10_000,
            seed: 0,
        }
    }
}

/// The estimate and what the search saw.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CemEstimate {
    /// P̂(failure) under the nominal model.
    pub probability: f64,
    /// Lower end of its 95 % interval (normal approximation of the weighted mean).
    pub lower: f64,
    /// Upper end (`None` when no final episode failed: the weighted sample says nothing).
    pub upper: Option<f64>,
    /// Final episodes that failed.
    pub final_failures: u64,
    /// The effective sample size of the failing final episodes' weights, `(Σw)²/Σw²`: the
    /// interval means little when it is small (a handful of weights carry the estimate).
    pub effective_failures: f64,
    /// The first failing episode of the fitting and the estimate (1-based), if any.
    pub first_failure_at: Option<u64>,
    /// Fitting iterations run.
    pub iterations: usize,
    /// Each iteration's elite level (the ρ-quantile of the miss distance; 0 once reached).
    pub levels: Vec<f64>,
    /// Every episode simulated (fitting and final).
    pub episodes: u64,
    /// The most likely failure among all of them.
    pub most_likely: Option<Failure>,
}

struct Sample {
    reset: Vec<f64>,
    draws: Vec<f64>,
    log_w: f64,
    log_l: f64,
    miss: f64,
    steps: usize,
}

/// The mean of draw component `c` at step `t` (0 past the fitted blocks).
fn mean_at(mu: &[Vec<f64>], t: usize, c: usize, block: usize) -> f64 {
    mu.get(t / block.max(1)).map_or(0.0, |m| m[c])
}

fn sample<S: Simulator>(
    sim: &mut S,
    (mu_reset, mu): (&[f64], &[Vec<f64>]),
    block: usize,
    rng: &mut Pcg64Mcg,
    max_steps: usize,
) -> Sample {
    let d = sim.draws_per_step();
    let mut log_w = 0.0;
    let reset: Vec<f64> = mu_reset
        .iter()
        .map(|&m| {
            let e: f64 = StandardNormal.sample(rng);
            log_w += 0.5 * m * m - m * (m + e);
            m + e
        })
        .collect();
    let mut state = sim.start(&reset);
    let (mut draws, mut log_l, mut steps) = (Vec::new(), sim.reset_log_density(&reset), 0);
    let mut z = vec![0.0; d];
    for t in 0..max_steps {
        for (c, v) in z.iter_mut().enumerate() {
            let m = mean_at(mu, t, c, block);
            let e: f64 = StandardNormal.sample(rng);
            *v = m + e;
            log_w += 0.5 * m * m - m * *v;
        }
        log_l += sim.log_density(&z);
        draws.extend_from_slice(&z);
        steps += 1;
        if sim.step(&mut state, &z) {
            break;
        }
    }
    Sample {
        miss: sim.miss(&state),
        reset,
        draws,
        log_w,
        log_l,
        steps,
    }
}

/// `ln p(x)/q_μ(x)` of a sample's draws: `Σ (μ²/2 − μ·z)`.
fn log_ratio((mu_reset, mu): (&[f64], &[Vec<f64>]), block: usize, d: usize, x: &Sample) -> f64 {
    let r: f64 = mu_reset
        .iter()
        .zip(&x.reset)
        .map(|(m, z)| 0.5 * m * m - m * z)
        .sum();
    r + x
        .draws
        .iter()
        .enumerate()
        .map(|(k, z)| {
            let m = mean_at(mu, k / d, k % d, block);
            0.5 * m * m - m * z
        })
        .sum::<f64>()
}

/// Keeps `x` as the most likely failure so far when it failed and is likelier.
fn keep(x: &Sample, episodes: u64, best: &mut Option<Failure>) {
    if x.miss <= 0.0 && best.as_ref().is_none_or(|b| x.log_l > b.log_likelihood) {
        *best = Some(Failure {
            reset: x.reset.clone(),
            draws: x.draws.clone(),
            log_likelihood: x.log_l,
            miss: x.miss,
            steps: x.steps,
            found_after: episodes,
        });
    }
}

/// Fits the proposal and estimates the failure probability of `sim` under the nominal
/// model (module doc).
pub fn estimate<S: Simulator>(sim: &mut S, s: &CemSettings) -> CemEstimate {
    let mut rng = Pcg64Mcg::seed_from_u64(s.seed);
    let d = sim.draws_per_step().max(1);
    let block = s.block_steps.max(1);
    // μ[b][c]: the mean of component c over the steps of block b.
    let mut mu: Vec<Vec<f64>> = Vec::new();
    // The reset draws' means (one each: a reset is one draw per component).
    let mut mu_reset = vec![0.0; sim.reset_draws()];
    let mut episodes = 0u64;
    let mut most_likely: Option<Failure> = None;
    let mut first_failure_at = None;
    let mut levels = Vec::new();
    let mut iterations = 0;
    for _ in 0..s.iterations {
        iterations += 1;
        let mut batch: Vec<Sample> = (0..s.per_iteration.max(1))
            .map(|_| {
                episodes += 1;
                let x = sample(sim, (&mu_reset, &mu), block, &mut rng, s.max_steps);
                if x.miss <= 0.0 {
                    first_failure_at.get_or_insert(episodes);
                }
                keep(&x, episodes, &mut most_likely);
                x
            })
            .collect();
        batch.sort_by(|a, b| a.miss.total_cmp(&b.miss));
        let k = ((s.elite_fraction * batch.len() as f64).ceil() as usize).clamp(1, batch.len());
        let level = batch[k - 1].miss.max(0.0);
        levels.push(level);
        let elite: Vec<&Sample> = batch.iter().filter(|x| x.miss <= level).collect();
        // μ_new[b][c] = Σ w·z / Σ w over the elite episodes' draws of component c in block
        // b (weights relative to the largest, for range).
        let top = elite
            .iter()
            .map(|x| x.log_w)
            .fold(f64::NEG_INFINITY, f64::max);
        let blocks = elite
            .iter()
            .map(|x| (x.draws.len() / d).div_ceil(block))
            .max()
            .unwrap_or(0);
        let (mut num, mut den) = (vec![vec![0.0; d]; blocks], vec![vec![0.0; d]; blocks]);
        for x in &elite {
            let w = (x.log_w - top).exp();
            for (k, &z) in x.draws.iter().enumerate() {
                let (t, c) = (k / d, k % d);
                num[t / block][c] += w * z;
                den[t / block][c] += w;
            }
        }
        let (mut num_r, mut den_r) = (vec![0.0; mu_reset.len()], 0.0);
        for x in &elite {
            let w = (x.log_w - top).exp();
            for (n, z) in num_r.iter_mut().zip(&x.reset) {
                *n += w * z;
            }
            den_r += w;
        }
        if den_r > 0.0 {
            for (m, n) in mu_reset.iter_mut().zip(&num_r) {
                *m = s.smoothing * (n / den_r) + (1.0 - s.smoothing) * *m;
            }
        }
        if mu.len() < blocks {
            mu.resize(blocks, vec![0.0; d]);
        }
        for b in 0..blocks {
            for c in 0..d {
                if den[b][c] > 0.0 {
                    mu[b][c] =
                        s.smoothing * (num[b][c] / den[b][c]) + (1.0 - s.smoothing) * mu[b][c];
                }
            }
        }
        if level <= 0.0 {
            break;
        }
    }
    // The estimate from the fitted proposal, mixed defensively with the model (Hesterberg,
    // Technometrics 37, 1995): q = α·p + (1 − α)·q_μ, so w = p/q = 1/(α + (1 − α)·q_μ/p) ≤ 1/α
    // — a failure mode the fitted shift misses can no longer carry an unbounded weight.
    let m = s.final_samples.max(1);
    let alpha = s.defensive.clamp(0.0, 1.0);
    let (none_r, none) = (vec![0.0; mu_reset.len()], Vec::new());
    let (mut sum, mut sum_sq, mut fails) = (0.0f64, 0.0f64, 0u64);
    for _ in 0..m {
        episodes += 1;
        let nominal = rand::Rng::random::<f64>(&mut rng) < alpha;
        let mut x = if nominal {
            sample(sim, (&none_r, &none), block, &mut rng, s.max_steps)
        } else {
            sample(sim, (&mu_reset, &mu), block, &mut rng, s.max_steps)
        };
        if nominal {
            x.log_w = log_ratio((&mu_reset, &mu), block, sim.draws_per_step().max(1), &x);
        }
        keep(&x, episodes, &mut most_likely);
        if x.miss <= 0.0 {
            first_failure_at.get_or_insert(episodes);
            // x.log_w = ln p/q_μ.
            let w = 1.0 / (alpha + (1.0 - alpha) * (-x.log_w).exp());
            sum += w;
            sum_sq += w * w;
            fails += 1;
        }
    }
    let n = m as f64;
    let p = sum / n;
    let se = ((sum_sq / n - p * p).max(0.0) / n).sqrt();
    CemEstimate {
        probability: p,
        lower: (p - Z_95 * se).max(0.0),
        upper: (fails > 0).then_some(p + Z_95 * se),
        final_failures: fails,
        effective_failures: if sum_sq > 0.0 {
            sum * sum / sum_sq
        } else {
            0.0
        },
        first_failure_at,
        iterations,
        levels,
        episodes,
        most_likely,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assess::stress::toy::Walk;

    /// P(x_T ≥ b) for a walk of T standard normal steps: 1 − Φ(b/√T). With b/√T = 3.5 it is
    /// 2.326e-4 — a plain Monte Carlo of 5,000 episodes would see about one failure. The
    /// estimate from 5,000 fitted episodes (plus the fitting's) lands within its interval
    /// of the truth on several seeds, and the interval is honest.
    #[test]
    fn the_importance_sampling_estimate_is_unbiased_on_a_known_tail() {
        let truth = 2.326_291_7e-4;
        let mut inside = 0;
        let mut estimates = Vec::new();
        for seed in 0..8 {
            let mut walk = Walk {
                steps: 16,
                start_sd: 0.0,
                scale: 1.0,
                barrier: 14.0,
                band: None,
            };
            let e = estimate(
                &mut walk,
                &CemSettings {
                    per_iteration: 300,
                    final_samples: 5000,
                    seed,
                    ..CemSettings::default()
                },
            );
            assert!(e.final_failures > 500, "{e:?}");
            let up = e.upper.unwrap();
            inside += usize::from(e.lower <= truth && truth <= up);
            estimates.push(e.probability);
            // The most likely failure of the walk puts b/T on every step: log-likelihood
            // T·log φ(b/T) = 16·(−(14/16)²/2 − ln √(2π)) = −20.83; a found one is near it.
            let best = e.most_likely.unwrap();
            assert!(
                best.log_likelihood < -20.83 && best.log_likelihood > -30.0,
                "{best:?}"
            );
        }
        assert!(
            inside >= 6,
            "{inside} of 8 intervals hold the truth: {estimates:?}"
        );
        let mean = estimates.iter().sum::<f64>() / estimates.len() as f64;
        assert!(
            (mean / truth - 1.0).abs() < 0.1,
            "mean {mean}, truth {truth}"
        );
    }
}
