//! The environments a PPO rollout steps: the single ownship's [`VecEnv`], or a multi-agent
//! scenario's [`MultiVecEnv`] whose rows are every learning aircraft of every episode (one
//! shared policy), with the other aircraft flown by their `[[aircraft]]` controllers.

use std::sync::Arc;

use crate::agents::{Baselines, Policy};
use crate::sim::multi_vec_env::MultiVecEnv;
use crate::sim::scenario::Scenario;
use crate::sim::vec_env::{EpisodeStats, VecEnv};
use crate::sim::{MadeEnv, make_training_env};

/// The rollout's environments.
pub(crate) enum Envs {
    /// One ownship per row.
    Single(VecEnv<MadeEnv>),
    /// One learning aircraft per row; `pilots[i][k]` flies aircraft `k` of episode `i` when
    /// it is not a learner.
    Multi {
        envs: MultiVecEnv,
        pilots: Vec<Vec<Option<Box<dyn Policy + Send>>>>,
    },
}

impl Envs {
    /// `rows` rows of `scenario`, seeded from `seed`.
    pub(crate) fn new(
        scenario: &Arc<Scenario>,
        baselines: &Baselines,
        rows: usize,
        seed: u64,
    ) -> Self {
        if !scenario.is_multi() {
            return Envs::Single(VecEnv::new(rows, seed, |s| make_training_env(scenario, s)));
        }
        let envs = MultiVecEnv::new(rows, seed, scenario);
        let pilots = (0..envs.episodes())
            .map(|_| crate::agents::aircraft_pilots(scenario, baselines))
            .collect();
        Envs::Multi { envs, pilots }
    }

    /// The rollout state a checkpoint carries: the episodes in flight, `next_obs` and the
    /// `recent` episodes.
    pub(crate) fn rollout_state(
        &self,
        next_obs: &[f32],
        recent: &std::collections::VecDeque<EpisodeStats>,
    ) -> crate::agents::checkpoint::RolloutState {
        use crate::agents::checkpoint::RolloutState;
        match self {
            Envs::Single(v) => RolloutState::capture(v, next_obs, recent),
            Envs::Multi { envs, .. } => RolloutState::capture_multi(envs, next_obs, recent),
        }
    }

    /// Puts the episodes of a checkpoint's rollout back; returns the next observations and
    /// the recent episodes.
    pub(crate) fn restore_rollout(
        &mut self,
        r: &crate::agents::checkpoint::RolloutState,
    ) -> Result<(Vec<f32>, std::collections::VecDeque<EpisodeStats>), String> {
        match self {
            Envs::Single(v) => r.restore(v),
            Envs::Multi { envs, .. } => r.restore_multi(envs),
        }
    }

    pub(crate) fn observation_dim(&self) -> usize {
        match self {
            Envs::Single(v) => v.observation_dim(),
            Envs::Multi { envs, .. } => envs.observation_dim(),
        }
    }
    pub(crate) fn action_dim(&self) -> usize {
        match self {
            Envs::Single(v) => v.action_dim(),
            Envs::Multi { envs, .. } => envs.action_dim(),
        }
    }
    pub(crate) fn obs(&self) -> &[f32] {
        match self {
            Envs::Single(v) => &v.obs,
            Envs::Multi { envs, .. } => &envs.obs,
        }
    }
    pub(crate) fn final_obs(&self) -> &[f32] {
        match self {
            Envs::Single(v) => &v.final_obs,
            Envs::Multi { envs, .. } => &envs.final_obs,
        }
    }
    pub(crate) fn rewards(&self) -> &[f32] {
        match self {
            Envs::Single(v) => &v.rewards,
            Envs::Multi { envs, .. } => &envs.rewards,
        }
    }
    pub(crate) fn terminated(&self) -> &[bool] {
        match self {
            Envs::Single(v) => &v.terminated,
            Envs::Multi { envs, .. } => &envs.terminated,
        }
    }
    pub(crate) fn truncated(&self) -> &[bool] {
        match self {
            Envs::Single(v) => &v.truncated,
            Envs::Multi { envs, .. } => &envs.truncated,
        }
    }
    pub(crate) fn conflicts(&self) -> &[bool] {
        match self {
            Envs::Single(v) => &v.conflicts,
            Envs::Multi { envs, .. } => &envs.conflicts,
        }
    }
    /// Which rows' current observations belong to an aircraft still flying (`None`: every
    /// row, always — the single ownship).
    pub(crate) fn active(&self) -> Option<&[bool]> {
        match self {
            Envs::Single(_) => None,
            Envs::Multi { envs, .. } => Some(&envs.active),
        }
    }
    pub(crate) fn step(&mut self, actions: &[f32]) {
        match self {
            Envs::Single(v) => v.step(actions),
            Envs::Multi { envs, pilots } => envs.step(actions, &mut |i, env, k, row| {
                let p = pilots[i][k]
                    .as_mut()
                    .expect("a pilot for every aircraft that is not a learner");
                p.act(env.aircraft(k), env.observation(k), row);
            }),
        }
    }
    pub(crate) fn drain_finished(&mut self) -> Vec<EpisodeStats> {
        match self {
            Envs::Single(v) => v.drain_finished(),
            Envs::Multi { envs, .. } => envs.drain_finished(),
        }
    }
    /// MAPPO: keeps every episode's global state from now on (multi-agent rows only).
    pub(crate) fn track_global_state(&mut self) {
        if let Envs::Multi { envs, .. } = self {
            envs.track_global_state();
        }
    }
    /// The global state row `r` sees now, and the one its flight ended in (empty for the
    /// single ownship, or when not tracked).
    pub(crate) fn global_state(&self, r: usize, at_end: bool) -> &[f32] {
        match self {
            Envs::Multi { envs, .. } if envs.state_dim() > 0 => {
                if at_end {
                    envs.final_state_of_row(r)
                } else {
                    envs.state_of_row(r)
                }
            }
            _ => &[],
        }
    }
    pub(crate) fn set_training_progress(&mut self, p: f64) {
        if let Envs::Single(v) = self {
            v.set_training_progress(p);
        }
    }
}
