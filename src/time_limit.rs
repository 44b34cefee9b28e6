//! Gymnasium's `TimeLimit`: the episode cap as truncation, outside the dynamics.

use crate::env::{Env, StepInfo, Transition};

/// Truncates episodes after `max_steps` steps. A step that terminates is never also
/// reported as truncated.
#[derive(Clone)]
pub struct TimeLimit<E> {
    env: E,
    max_steps: u32,
    elapsed: u32,
}

impl<E: Env> TimeLimit<E> {
    pub fn new(env: E, max_steps: u32) -> Self {
        TimeLimit {
            env,
            max_steps,
            elapsed: 0,
        }
    }
    pub fn inner(&self) -> &E {
        &self.env
    }
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.env
    }
    pub fn max_steps(&self) -> u32 {
        self.max_steps
    }
}

impl<E: Env> Env for TimeLimit<E> {
    fn observation_dim(&self) -> usize {
        self.env.observation_dim()
    }
    fn action_dim(&self) -> usize {
        self.env.action_dim()
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> StepInfo {
        self.elapsed = 0;
        self.env.reset(seed, obs)
    }
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Transition {
        let mut t = self.env.step(action, obs);
        self.elapsed += 1;
        if self.elapsed >= self.max_steps && !t.terminated {
            t.truncated = true;
        }
        t
    }
}
