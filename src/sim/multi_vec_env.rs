//! Multi-agent episodes stepped together for a shared policy: every learning aircraft of
//! every episode is one row of flat buffers laid out like [`crate::sim::VecEnv`]'s, so one
//! batched policy pass serves them all and the trainer's batch is rows × steps.
//!
//! An aircraft that has left (goal, conflict, truncation) keeps its row until its episode
//! ends: the row is *inactive* ([`MultiVecEnv::active`] false) — its observation is stale,
//! its reward 0 and it counts as terminated — and the trainer drops such rows from the batch
//! (masked rows of a fixed rollout, compacted before the update). When no aircraft of an
//! episode is flying, the episode resets and its rows are active again.

use std::sync::Arc;

use crate::sim::multi_env::{MultiEnv, MultiEnvState};
use crate::sim::scenario::Scenario;
use crate::sim::vec_env::EpisodeStats;

/// Flies aircraft `k` of episode `i` that is not a learner: `(i, env, k, action)`.
pub type Pilot<'a> = dyn FnMut(usize, &MultiEnv, usize, &mut [f32]) + 'a;

/// The episodes and rows between two steps ([`MultiVecEnv::state`]; floats as their bits).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MultiVecEnvState {
    episodes: Vec<MultiEnvState>,
    /// Each row's current observation.
    obs: Vec<u32>,
    /// Whether each row's aircraft flies.
    active: Vec<bool>,
    /// Each row's running return (f64 bits).
    returns: Vec<u64>,
}

/// `episodes` multi-agent episodes, `learners` rows each.
pub struct MultiVecEnv {
    envs: Vec<MultiEnv>,
    learners: usize,
    obs_dim: usize,
    act_dim: usize,
    /// Current observations, `rows × obs_dim` (after auto-reset for finished episodes).
    pub obs: Vec<f32>,
    /// Observation that ended the row's flight, valid where `terminated || truncated`.
    pub final_obs: Vec<f32>,
    /// Rewards of the last step (0 for a row that was inactive).
    pub rewards: Vec<f32>,
    /// The row's flight ended inside the MDP at the last step (also true for an inactive
    /// row, so that nothing bootstraps across it).
    pub terminated: Vec<bool>,
    /// The row's flight was cut by the time limit at the last step.
    pub truncated: Vec<bool>,
    /// The last step was a conflict for the row's aircraft.
    pub conflicts: Vec<bool>,
    /// Whether each row's current observation belongs to an aircraft still flying: the
    /// rows the next step's decisions count for.
    pub active: Vec<bool>,
    /// MAPPO's global state of each episode, `episodes × state_dim` (empty unless
    /// [`MultiVecEnv::track_global_state`]).
    pub states: Vec<f32>,
    /// The global state when the row's flight ended, `rows × state_dim`, valid where
    /// `terminated || truncated` (empty unless tracked).
    pub final_states: Vec<f32>,
    state_dim: usize,
    returns: Vec<f64>,
    finished: Vec<EpisodeStats>,
    actions: Vec<f32>,
}

impl MultiVecEnv {
    /// `rows / learners` episodes of `scenario` (`rows` a multiple of its learning aircraft),
    /// episode `i` seeded with `seed + i` (its aircraft `k` with `seed + i + k`).
    pub fn new(rows: usize, seed: u64, scenario: &Arc<Scenario>) -> Self {
        let learners = scenario.learner_count();
        assert!(
            learners > 0 && rows.is_multiple_of(learners),
            "rows per learner"
        );
        let episodes = rows / learners;
        let envs: Vec<MultiEnv> = (0..episodes)
            .map(|i| MultiEnv::new(scenario.clone(), seed.wrapping_add(i as u64)))
            .collect();
        let obs_dim = scenario.observation_dim();
        let act_dim = scenario.action_dim();
        let aircraft = scenario.aircraft.len();
        let mut v = MultiVecEnv {
            envs,
            learners,
            obs_dim,
            act_dim,
            obs: vec![0.0; rows * obs_dim],
            final_obs: vec![0.0; rows * obs_dim],
            rewards: vec![0.0; rows],
            terminated: vec![false; rows],
            truncated: vec![false; rows],
            conflicts: vec![false; rows],
            active: vec![true; rows],
            states: Vec::new(),
            final_states: Vec::new(),
            state_dim: 0,
            returns: vec![0.0; rows],
            finished: Vec::new(),
            actions: vec![0.0; aircraft * act_dim],
        };
        v.reset(seed);
        v
    }

    /// Rows (learning aircraft × episodes).
    pub fn len(&self) -> usize {
        self.envs.len() * self.learners
    }
    /// Never true.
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
    /// Keeps every episode's global state ([`MultiEnv::global_state`]) in
    /// [`MultiVecEnv::states`] from now on, and each row's at the end of its flight in
    /// [`MultiVecEnv::final_states`] (MAPPO's critic reads them).
    pub fn track_global_state(&mut self) {
        let sd = self
            .envs
            .first()
            .map_or(0, |e| e.scenario().global_state_dim());
        self.state_dim = sd;
        self.states = vec![0.0; self.envs.len() * sd];
        self.final_states = vec![0.0; self.len() * sd];
        for i in 0..self.envs.len() {
            self.copy_state(i);
        }
    }

    /// Length of one global state (0 unless tracked).
    pub fn state_dim(&self) -> usize {
        self.state_dim
    }

    /// The global state row `r`'s aircraft sees now (its episode's; tracked only).
    pub fn state_of_row(&self, r: usize) -> &[f32] {
        let (sd, i) = (self.state_dim, r / self.learners);
        &self.states[i * sd..(i + 1) * sd]
    }

    /// The global state when row `r`'s flight ended (tracked only).
    pub fn final_state_of_row(&self, r: usize) -> &[f32] {
        let sd = self.state_dim;
        &self.final_states[r * sd..(r + 1) * sd]
    }

    /// Episode `i`'s global state, when tracked.
    fn copy_state(&mut self, i: usize) {
        let sd = self.state_dim;
        if sd > 0 {
            self.envs[i].global_state(&mut self.states[i * sd..(i + 1) * sd]);
        }
    }

    /// Episode `i`.
    pub fn env(&self, i: usize) -> &MultiEnv {
        &self.envs[i]
    }
    /// Episodes in parallel.
    pub fn episodes(&self) -> usize {
        self.envs.len()
    }

    /// Reseeds and resets every episode (`seed + i` for episode `i`).
    pub fn reset(&mut self, seed: u64) {
        for i in 0..self.envs.len() {
            self.envs[i].reset(Some(seed.wrapping_add(i as u64)));
            self.copy_observations(i);
            self.copy_state(i);
        }
        self.active.iter_mut().for_each(|a| *a = true);
        self.returns.iter_mut().for_each(|r| *r = 0.0);
        self.finished.clear();
    }

    fn copy_observations(&mut self, i: usize) {
        let (d, l) = (self.obs_dim, self.learners);
        for (slot, &k) in self.envs[i].learners().iter().enumerate() {
            let row = i * l + slot;
            self.obs[row * d..(row + 1) * d].copy_from_slice(self.envs[i].observation(k));
        }
    }

    /// Steps every episode: each learning aircraft with its row of `actions` (`rows ×
    /// act_dim`; inactive rows ignored), every other aircraft with `pilot(env, k, action)`.
    /// Finished episodes reset at once.
    pub fn step(&mut self, actions: &[f32], pilot: &mut Pilot<'_>) {
        let (d, a, l, sd) = (self.obs_dim, self.act_dim, self.learners, self.state_dim);
        assert_eq!(actions.len(), self.len() * a, "actions buffer length");
        for i in 0..self.envs.len() {
            let env = &self.envs[i];
            for k in 0..env.aircraft_count() {
                let row = &mut self.actions[k * a..(k + 1) * a];
                if env.flying(k) && env.control(k) != crate::sim::scenario::multi::Control::Learner
                {
                    pilot(i, env, k, row);
                }
            }
            for (slot, &k) in env.learners().iter().enumerate() {
                let r = i * l + slot;
                self.actions[k * a..(k + 1) * a].copy_from_slice(&actions[r * a..(r + 1) * a]);
            }
            self.envs[i].step(&self.actions);
            self.copy_state(i);
            let env = &self.envs[i];
            for (slot, &k) in env.learners().iter().enumerate() {
                let r = i * l + slot;
                match env.transition(k) {
                    Some(t) if self.active[r] => {
                        self.rewards[r] = t.reward;
                        self.terminated[r] = t.terminated;
                        self.truncated[r] = t.truncated;
                        self.conflicts[r] = t.info.conflict;
                        self.returns[r] += t.reward as f64;
                        self.obs[r * d..(r + 1) * d].copy_from_slice(env.observation(k));
                        if t.done() {
                            self.final_obs[r * d..(r + 1) * d].copy_from_slice(env.observation(k));
                            if sd > 0 {
                                self.final_states[r * sd..(r + 1) * sd]
                                    .copy_from_slice(&self.states[i * sd..(i + 1) * sd]);
                            }
                            self.finished.push(EpisodeStats {
                                return_: self.returns[r],
                                length: t.info.steps,
                                success: t.info.goal_reached && t.info.conflict_steps == 0,
                                conflict_steps: t.info.conflict_steps,
                            });
                            self.returns[r] = 0.0;
                            self.active[r] = false;
                        }
                    }
                    _ => {
                        self.rewards[r] = 0.0;
                        self.terminated[r] = true;
                        self.truncated[r] = false;
                        self.conflicts[r] = false;
                        self.active[r] = false;
                    }
                }
            }
            if self.envs[i].done() {
                self.envs[i].reset(None);
                self.copy_observations(i);
                self.copy_state(i);
                for slot in 0..l {
                    self.active[i * l + slot] = true;
                }
            }
        }
    }

    /// Every episode mid-flight and every row, between two steps.
    pub fn state(&self) -> MultiVecEnvState {
        MultiVecEnvState {
            episodes: self.envs.iter().map(MultiEnv::state).collect(),
            obs: self.obs.iter().map(|o| o.to_bits()).collect(),
            active: self.active.clone(),
            returns: self.returns.iter().map(|r| r.to_bits()).collect(),
        }
    }

    /// Puts back what [`MultiVecEnv::state`] took from episodes of the same scenario and
    /// count (the global states recomputed where tracked).
    pub fn restore(&mut self, s: &MultiVecEnvState) -> Result<(), String> {
        if s.episodes.len() != self.envs.len()
            || s.obs.len() != self.obs.len()
            || s.active.len() != self.active.len()
            || s.returns.len() != self.returns.len()
        {
            return Err(format!(
                "a rollout state of {} multi-agent episodes and {} rows, the run has {} and {}",
                s.episodes.len(),
                s.active.len(),
                self.envs.len(),
                self.active.len()
            ));
        }
        for (i, e) in s.episodes.iter().enumerate() {
            self.envs[i].restore(e)?;
            self.copy_state(i);
        }
        self.obs = s.obs.iter().map(|&b| f32::from_bits(b)).collect();
        self.active.clone_from(&s.active);
        self.returns = s.returns.iter().map(|&b| f64::from_bits(b)).collect();
        self.finished.clear();
        Ok(())
    }

    /// Takes the agent-episodes (one per learning aircraft's flight) finished since the
    /// last call.
    pub fn drain_finished(&mut self) -> Vec<EpisodeStats> {
        std::mem::take(&mut self.finished)
    }
}
