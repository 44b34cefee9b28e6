//! Gymnasium's `TimeLimit`: the episode cap as truncation, outside the dynamics.

use crate::sim::UasEnv;
use crate::sim::env::{Env, StepInfo, Transition};

/// Truncates episodes after `max_steps` steps. A step that terminates is never also
/// reported as truncated.
#[derive(Clone)]
pub struct TimeLimit<E> {
    env: E,
    max_steps: u32,
    elapsed: u32,
}

impl<E: Env> TimeLimit<E> {
    /// Wraps `env` with a cap of `max_steps` steps per episode.
    pub fn new(env: E, max_steps: u32) -> Self {
        TimeLimit {
            env,
            max_steps,
            elapsed: 0,
        }
    }
    /// Steps of the current episode.
    pub fn elapsed(&self) -> u32 {
        self.elapsed
    }
    /// Sets the steps of the current episode (restoring a checkpointed episode).
    pub fn set_elapsed(&mut self, elapsed: u32) {
        self.elapsed = elapsed;
    }
    /// The wrapped environment.
    pub fn inner(&self) -> &E {
        &self.env
    }
}

impl<E: Env> Env for TimeLimit<E> {
    fn observation_dim(&self) -> usize {
        self.env.observation_dim()
    }
    fn action_dim(&self) -> usize {
        self.env.action_dim()
    }
    fn unwrapped(&self) -> &UasEnv {
        self.env.unwrapped()
    }
    fn unwrapped_mut(&mut self) -> &mut UasEnv {
        self.env.unwrapped_mut()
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
