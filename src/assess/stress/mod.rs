//! Stress testing: searching the disturbance model for the most likely failures of a policy
//! on an encounter, as adaptive stress testing does (Lee, Kochenderfer, Mengshoel, Brat &
//! Owen, "Adaptive Stress Testing of Airborne Collision Avoidance Systems", DASC 2015; Lee
//! et al., "Adaptive Stress Testing: Finding Likely Failure Events with Reinforcement
//! Learning", JAIR 69, 2020; the reference tools are POMDPStressTesting.jl and NASA's
//! AdaStress).
//!
//! The simulator is a black box stepped with the standard normals of each step's
//! disturbance draws ([`Simulator`]): the search chooses them, the simulator says when the
//! episode ends and how far it stayed from failing (the miss distance). Two searches:
//!
//! - [`mcts`]: a Monte-Carlo tree search over per-step draws with progressive widening,
//!   rewarded with the path's log-likelihood plus a terminal penalty growing with the miss
//!   distance (AST's reward), for the most likely failure path;
//! - [`cem`]: the cross-entropy method (Rubinstein & Kroese 2004) fitting a mean-shifted
//!   Gaussian proposal to the failing draws, then an importance-sampling estimate of the
//!   failure probability with its interval;
//! - [`subset`]: subset simulation (Au & Beck 2001), nested levels of the miss distance
//!   climbed with Markov chains over every step's draws: the fastest to a first failure
//!   where failures are rare, and a second estimate with its interval.
//!
//! Every simulated episode is counted, the searches' own rollouts included.

pub mod cem;
pub mod mcts;
pub mod study;
pub mod subset;
pub mod uas;

/// ln √(2π).
const LN_SQRT_2PI: f64 = crate::sim::uas_env::LN_SQRT_2PI;

/// The log-density of standard normal draws.
pub fn log_phi(z: &[f64]) -> f64 {
    z.iter().map(|z| -0.5 * z * z - LN_SQRT_2PI).sum()
}

/// A system under test, reset with chosen draws (where its reset has a density) and
/// stepped with chosen disturbance draws.
pub trait Simulator {
    /// What a search keeps to go on from a point of an episode.
    type State: Clone;
    /// Standard normals each step takes.
    fn draws_per_step(&self) -> usize;
    /// Standard normals the episode's reset takes (0: the search starts every episode the
    /// same way). Each maps to a reset draw of the scenario (a uniform one through Φ).
    fn reset_draws(&self) -> usize {
        0
    }
    /// The episode's first state, from `reset_draws` standard normals.
    fn start(&mut self, reset: &[f64]) -> Self::State;
    /// The log-density of the reset values those draws give, under the scenario (uniform
    /// draws: `−Σ ln width`, the same for all).
    fn reset_log_density(&self, _reset: &[f64]) -> f64 {
        0.0
    }
    /// One step with the draws `z` (`draws_per_step` of them); `true` when the episode ended.
    fn step(&mut self, state: &mut Self::State, z: &[f64]) -> bool;
    /// How far the episode so far stayed from failing (≤ 0: it failed), in the system's
    /// unit (metres of closest approach beyond the failure volume).
    fn miss(&self, state: &Self::State) -> f64;
    /// The log-density of one step's draws under the disturbance model (standard normals
    /// scaled by their σ: `log_phi(z) − Σ ln σ`).
    fn log_density(&self, z: &[f64]) -> f64 {
        log_phi(z)
    }
}

/// A failure found: the draws that cause it, their log-likelihood, its miss distance.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Failure {
    /// The reset's draws ([`Simulator::reset_draws`]; empty when it has none).
    pub reset: Vec<f64>,
    /// Every step's draws, concatenated.
    pub draws: Vec<f64>,
    /// Log-likelihood of the draws under the disturbance model.
    pub log_likelihood: f64,
    /// Miss distance (≤ 0).
    pub miss: f64,
    /// Steps of the episode.
    pub steps: usize,
    /// Episodes simulated up to and including the one that found it.
    pub found_after: u64,
}

/// Flies an episode from `state` with `prefix`'s draws first, then the generator's, and
/// returns `(draws of the whole episode after the state, their log-density, miss, steps)`.
pub fn rollout<S: Simulator>(
    sim: &mut S,
    mut state: S::State,
    rng: &mut impl rand::Rng,
    max_steps: usize,
) -> (Vec<f64>, f64, f64, usize) {
    use rand_distr::{Distribution, StandardNormal};
    let d = sim.draws_per_step();
    let mut draws = Vec::new();
    let mut log_l = 0.0;
    let mut steps = 0;
    for _ in 0..max_steps {
        let z: Vec<f64> = (0..d).map(|_| StandardNormal.sample(rng)).collect();
        log_l += sim.log_density(&z);
        draws.extend_from_slice(&z);
        steps += 1;
        if sim.step(&mut state, &z) {
            break;
        }
    }
    let miss = sim.miss(&state);
    (draws, log_l, miss, steps)
}

#[cfg(test)]
pub(crate) mod toy {
    //! A simulator whose failures are known in closed form: a walk `x_t = x_{t−1} + a·z_t`
    //! over `steps` steps, failing when `x` ends at or above `barrier`, or — `band` — when
    //! one step's draw falls in a narrow band (a planted failure).

    use super::Simulator;

    #[derive(Debug, Clone)]
    pub struct Walk {
        pub steps: usize,
        /// σ of a Gaussian start `x_0 = start_sd·z` (0: x_0 = 0, no reset draw).
        pub start_sd: f64,
        pub scale: f64,
        pub barrier: f64,
        /// Step and `[lo, hi)` of a planted failure band (instead of the barrier).
        pub band: Option<(usize, f64, f64)>,
    }

    #[derive(Debug, Clone)]
    pub struct State {
        pub t: usize,
        pub x: f64,
        pub hit: bool,
        pub closest: f64,
    }

    impl Simulator for Walk {
        type State = State;
        fn draws_per_step(&self) -> usize {
            1
        }
        fn reset_draws(&self) -> usize {
            usize::from(self.start_sd > 0.0)
        }
        fn start(&mut self, reset: &[f64]) -> State {
            State {
                t: 0,
                x: reset.first().map_or(0.0, |z| self.start_sd * z),
                hit: false,
                closest: f64::INFINITY,
            }
        }
        fn step(&mut self, s: &mut State, z: &[f64]) -> bool {
            s.x += self.scale * z[0];
            if let Some((at, lo, hi)) = self.band
                && s.t == at
            {
                s.hit = z[0] >= lo && z[0] < hi;
                s.closest = if s.hit {
                    0.0
                } else {
                    (lo - z[0]).max(z[0] - hi)
                };
            }
            s.t += 1;
            s.t >= self.steps || s.hit
        }
        fn reset_log_density(&self, reset: &[f64]) -> f64 {
            if reset.is_empty() {
                return 0.0;
            }
            super::log_phi(reset) - reset.len() as f64 * self.start_sd.ln()
        }
        fn miss(&self, s: &State) -> f64 {
            match self.band {
                Some(_) if s.hit => -1.0,
                Some(_) => s.closest,
                None => self.barrier - s.x,
            }
        }
    }
}
