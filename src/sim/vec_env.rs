//! N environments stepped together, with auto-reset and flat `f32` buffers, so that a
//! trainer can run one batched policy forward pass per step. Generic over the [`Env`] trait
//! (monomorphised: no dynamic dispatch in the hot path), so wrappers slot in.

use crate::sim::env::Env;

/// A finished episode, as seen by the trainer's statistics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeStats {
    /// Sum of the raw (unscaled) rewards.
    pub return_: f64,
    /// Steps.
    pub length: u32,
    /// Goal reached without any conflict step.
    pub success: bool,
    /// Conflict steps of the episode: its cost for constrained algorithms.
    pub conflict_steps: u32,
}

/// `n` environments. Environment `i` is seeded with `seed + i` at [`VecEnv::reset`];
/// afterwards each continues its own random stream, so the same seed gives the same
/// trajectories, bit for bit.
pub struct VecEnv<E> {
    envs: Vec<E>,
    obs_dim: usize,
    act_dim: usize,
    /// Current observations, `n × obs_dim` (after auto-reset for finished envs).
    pub obs: Vec<f32>,
    /// Observation that ended the episode, valid where `terminated || truncated`
    /// (needed to bootstrap truncated episodes).
    pub final_obs: Vec<f32>,
    /// Rewards of the last step.
    pub rewards: Vec<f32>,
    /// Episode ended inside the MDP at the last step.
    pub terminated: Vec<bool>,
    /// Episode cut by a time limit at the last step.
    pub truncated: Vec<bool>,
    /// The last step was a conflict (its segment came inside a separation zone): the
    /// per-step cost of constrained algorithms and the count of unsafe exploration.
    pub conflicts: Vec<bool>,
    returns: Vec<f64>,
    /// Episodes finished since the last [`VecEnv::drain_finished`].
    finished: Vec<EpisodeStats>,
}

impl<E: Env> VecEnv<E> {
    /// `n` environments made by `make(seed + i)`, reset with those seeds.
    pub fn new(n: usize, seed: u64, mut make: impl FnMut(u64) -> E) -> Self {
        assert!(n > 0, "VecEnv needs at least one environment");
        let envs: Vec<E> = (0..n).map(|i| make(seed.wrapping_add(i as u64))).collect();
        let obs_dim = envs[0].observation_dim();
        let act_dim = envs[0].action_dim();
        let mut v = VecEnv {
            envs,
            obs_dim,
            act_dim,
            obs: vec![0.0; n * obs_dim],
            final_obs: vec![0.0; n * obs_dim],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            conflicts: vec![false; n],
            returns: vec![0.0; n],
            finished: Vec::new(),
        };
        v.reset(seed);
        v
    }

    /// Tells every environment how far training has come (steps done over the budget): the
    /// curriculum's width for their next resets ([`crate::sim::UasEnv::set_training_progress`]).
    pub fn set_training_progress(&mut self, p: f64) {
        for e in &mut self.envs {
            e.unwrapped_mut().set_training_progress(p);
        }
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }
    /// Never true (at least one environment).
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }
    /// Length of one observation.
    pub fn observation_dim(&self) -> usize {
        self.obs_dim
    }
    /// Length of one action.
    pub fn action_dim(&self) -> usize {
        self.act_dim
    }
    /// Environment `i`.
    pub fn env(&self, i: usize) -> &E {
        &self.envs[i]
    }

    /// Environment `i`, mutably.
    pub fn env_mut(&mut self, i: usize) -> &mut E {
        &mut self.envs[i]
    }
    /// The running (unscaled) return of each environment's current episode.
    pub fn episode_returns(&self) -> &[f64] {
        &self.returns
    }
    /// Restores the running returns (a checkpointed rollout); lengths must match.
    pub fn set_episode_returns(&mut self, returns: &[f64]) {
        self.returns.copy_from_slice(returns);
    }

    /// Reseeds and resets every environment (`seed + i` for environment `i`).
    pub fn reset(&mut self, seed: u64) {
        let d = self.obs_dim;
        for (i, env) in self.envs.iter_mut().enumerate() {
            env.reset(
                Some(seed.wrapping_add(i as u64)),
                &mut self.obs[i * d..(i + 1) * d],
            );
        }
        self.returns.iter_mut().for_each(|r| *r = 0.0);
        self.finished.clear();
    }

    /// Steps every environment with its slice of `actions` (`n × act_dim`). Finished
    /// environments are reset at once; their last observation goes to `final_obs`.
    pub fn step(&mut self, actions: &[f32]) {
        let (d, a) = (self.obs_dim, self.act_dim);
        assert_eq!(actions.len(), self.envs.len() * a, "actions buffer length");
        for (i, env) in self.envs.iter_mut().enumerate() {
            let obs = &mut self.obs[i * d..(i + 1) * d];
            let t = env.step(&actions[i * a..(i + 1) * a], obs);
            self.rewards[i] = t.reward;
            self.terminated[i] = t.terminated;
            self.truncated[i] = t.truncated;
            self.conflicts[i] = t.info.conflict;
            self.returns[i] += t.reward as f64;
            if t.done() {
                self.final_obs[i * d..(i + 1) * d].copy_from_slice(obs);
                self.finished.push(EpisodeStats {
                    return_: self.returns[i],
                    length: t.info.steps,
                    success: t.info.goal_reached && t.info.conflict_steps == 0,
                    conflict_steps: t.info.conflict_steps,
                });
                self.returns[i] = 0.0;
                env.reset(None, obs);
            }
        }
    }

    /// Takes the episodes finished since the last call.
    pub fn drain_finished(&mut self) -> Vec<EpisodeStats> {
        std::mem::take(&mut self.finished)
    }
}
