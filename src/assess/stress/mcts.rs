//! Adaptive stress testing's Monte-Carlo tree search (Lee et al., JAIR 2020, §4): the tree's
//! actions are one step's disturbance draws, added by progressive widening (a node visited
//! n times has at most ⌈k·n^α⌉ children, each a fresh draw from the model); a new node is
//! valued by a rollout with the model's draws to the end of the episode. A path's reward is
//! its log-likelihood plus, at the end, 0 for a failure and `−(penalty + scale·miss)`
//! otherwise, so the search climbs towards failures and, among them, the likeliest. UCB1
//! selects among children on rewards normalised by the range seen so far.

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

use crate::assess::stress::{Failure, Simulator, rollout};

/// The search's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MctsSettings {
    /// Iterations: each adds a node and flies one rollout to the episode's end (an episode).
    pub iterations: usize,
    /// Progressive widening's k.
    pub widen_k: f64,
    /// Progressive widening's α.
    pub widen_alpha: f64,
    /// UCB1's exploration constant on rewards normalised to [0, 1].
    pub exploration: f64,
    /// The terminal penalty of an episode that did not fail.
    pub penalty: f64,
    /// …plus this much per unit of miss distance.
    pub miss_scale: f64,
    /// Steps at most per episode.
    pub max_steps: usize,
    /// Seed of the draws.
    pub seed: u64,
}

impl Default for MctsSettings {
    /// 1,000 iterations, k = 1, α = 0.5, exploration 0.5, penalty 10⁴ plus 10 per metre of
    /// miss distance (a log-likelihood differs by a few tens between plausible paths: a
    /// metre closer outweighs it), 10,000 steps, seed 0.
    fn default() -> Self {
        MctsSettings {
            iterations: 1000,
            widen_k: 1.0,
            widen_alpha: 0.5,
            exploration: 0.5,
            penalty: 1.0e4,
            miss_scale: 10.0,
            max_steps: 10_000,
            seed: 0,
        }
    }
}

struct Node<St> {
    state: St,
    /// Log-likelihood of the draws from the root to here.
    log_l: f64,
    depth: usize,
    ended: bool,
    visits: u32,
    value_sum: f64,
    children: Vec<(Vec<f64>, usize)>,
}

/// What the search found.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MctsResult {
    /// The most likely failure found (`None`: none found).
    pub most_likely: Option<Failure>,
    /// Failing episodes among the rollouts.
    pub failures: u64,
    /// Episodes simulated (one per iteration).
    pub episodes: u64,
    /// The first episode that failed (1-based), if any.
    pub first_failure_at: Option<u64>,
    /// The smallest miss distance seen.
    pub closest_miss: f64,
}

/// Searches `sim` for its most likely failure (module doc).
pub fn search<S: Simulator>(sim: &mut S, s: &MctsSettings) -> MctsResult {
    let mut rng = Pcg64Mcg::seed_from_u64(s.seed);
    let d = sim.draws_per_step();
    // With reset draws the root's children are resets (their state the episode's start);
    // the root's own state is never stepped.
    let r = sim.reset_draws();
    let root_state = sim.start(&vec![0.0; r]);
    let mut nodes: Vec<Node<S::State>> = vec![Node {
        state: root_state,
        log_l: 0.0,
        depth: 0,
        ended: false,
        visits: 0,
        value_sum: 0.0,
        children: Vec::new(),
    }];
    let terminal = |miss: f64| {
        if miss <= 0.0 {
            0.0
        } else {
            -(s.penalty + s.miss_scale * miss)
        }
    };
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut result = MctsResult {
        most_likely: None,
        failures: 0,
        episodes: 0,
        first_failure_at: None,
        closest_miss: f64::INFINITY,
    };
    for _ in 0..s.iterations {
        result.episodes += 1;
        // Selection down to a node that may widen (or an ended one).
        let mut path = vec![0usize];
        let mut draws: Vec<f64> = Vec::new();
        let mut reset: Vec<f64> = Vec::new();
        let value;
        loop {
            let at = *path.last().expect("the root");
            let node = &nodes[at];
            if node.ended {
                value = node.log_l + terminal(sim.miss(&node.state));
                break;
            }
            let allowed =
                (s.widen_k * (node.visits.max(1) as f64).powf(s.widen_alpha)).ceil() as usize;
            if node.children.len() < allowed || node.depth + 1 >= s.max_steps {
                // Expansion: a fresh draw for the next step (at a resetting root: for the
                // reset), then a rollout.
                let resetting = at == 0 && r > 0;
                let n = if resetting { r } else { d };
                let z: Vec<f64> = (0..n).map(|_| StandardNormal.sample(&mut rng)).collect();
                let (state, ended, log_l, depth) = if resetting {
                    (sim.start(&z), false, sim.reset_log_density(&z), 0)
                } else {
                    let mut state = node.state.clone();
                    let ended = sim.step(&mut state, &z) || node.depth + 1 >= s.max_steps;
                    (
                        state,
                        ended,
                        node.log_l + sim.log_density(&z),
                        node.depth + 1,
                    )
                };
                if resetting {
                    reset = z.clone();
                } else {
                    draws.extend_from_slice(&z);
                }
                let (rest, rest_l, miss, rest_steps) = if ended {
                    (Vec::new(), 0.0, sim.miss(&state), 0)
                } else {
                    rollout(sim, state.clone(), &mut rng, s.max_steps - depth)
                };
                let child = nodes.len();
                nodes[at].children.push((z, child));
                nodes.push(Node {
                    state,
                    log_l,
                    depth,
                    ended,
                    visits: 0,
                    value_sum: 0.0,
                    children: Vec::new(),
                });
                path.push(child);
                result.closest_miss = result.closest_miss.min(miss);
                let total_l = log_l + rest_l;
                if miss <= 0.0 {
                    result.failures += 1;
                    result.first_failure_at.get_or_insert(result.episodes);
                    if result
                        .most_likely
                        .as_ref()
                        .is_none_or(|b| total_l > b.log_likelihood)
                    {
                        draws.extend_from_slice(&rest);
                        result.most_likely = Some(Failure {
                            reset: reset.clone(),
                            draws: draws.clone(),
                            log_likelihood: total_l,
                            miss,
                            steps: depth + rest_steps,
                            found_after: result.episodes,
                        });
                    }
                }
                value = total_l + terminal(miss);
                break;
            }
            // UCB1 on normalised values.
            let n = node.visits.max(1) as f64;
            let span = (hi - lo).max(1e-9);
            let (best, z) = node
                .children
                .iter()
                .map(|(z, c)| {
                    let ch = &nodes[*c];
                    let q = if ch.visits == 0 {
                        f64::INFINITY
                    } else {
                        (ch.value_sum / ch.visits as f64 - lo) / span
                            + s.exploration * (n.ln() / ch.visits as f64).sqrt()
                    };
                    (q, (z, *c))
                })
                .max_by(|a, b| a.0.total_cmp(&b.0))
                .map(|(_, zc)| (zc.1, zc.0.clone()))
                .expect("a node that may not widen has children");
            if at == 0 && r > 0 {
                reset = z;
            } else {
                draws.extend_from_slice(&z);
            }
            path.push(best);
        }
        lo = lo.min(value);
        hi = hi.max(value);
        for &i in &path {
            nodes[i].visits += 1;
            nodes[i].value_sum += value;
        }
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assess::stress::log_phi;
    use crate::assess::stress::toy::Walk;

    /// A planted failure: the walk fails only when step 3's draw lands in [2.0, 2.1) — a
    /// chance of 0.49 % per episode. The search finds it, and the failure's reported
    /// log-likelihood is that of its own draws.
    #[test]
    fn the_search_finds_a_planted_failure_and_reports_its_likelihood() {
        let mut walk = Walk {
            steps: 8,
            start_sd: 0.0,
            scale: 1.0,
            barrier: f64::INFINITY,
            band: Some((3, 2.0, 2.1)),
        };
        let r = search(
            &mut walk,
            &MctsSettings {
                iterations: 3000,
                seed: 1,
                ..MctsSettings::default()
            },
        );
        let f = r.most_likely.clone().expect("a failure found");
        assert!(f.draws[3] >= 2.0 && f.draws[3] < 2.1, "{f:?}");
        assert_eq!(f.steps, 4, "the episode ends at the failing step");
        assert_eq!(f.draws.len(), 4);
        assert!((f.log_likelihood - log_phi(&f.draws)).abs() < 1e-9);
        // The most likely failure is z = (0, 0, 0, 2.0): log-likelihood 4·log φ(0) − 2 =
        // −5.676; the one found is within a few units of it.
        assert!(
            f.log_likelihood < -5.675 && f.log_likelihood > -9.0,
            "{f:?}"
        );
        assert!(r.failures >= 1 && r.first_failure_at.is_some(), "{r:?}");
    }
}
