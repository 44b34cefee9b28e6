//! `workbench bench env`: environment steps per second, single thread, per experiment, with
//! the `straight` policy (episodes auto-reset through the time limit).

use std::sync::Arc;
use std::time::Instant;

use crate::env::{Env, UasEnv};
use crate::experiment::Experiment;
use crate::policy::{Policy, Straight};
use crate::time_limit::TimeLimit;

/// Result of one environment benchmark.
#[derive(Debug, Clone)]
pub struct EnvBench {
    pub experiment: String,
    pub steps: u64,
    /// Nanoseconds per step, policy included.
    pub ns_per_step: f64,
    /// Nanoseconds per step of the environment alone (fixed zero action).
    pub env_ns_per_step: f64,
}

fn time_steps(
    env: &mut TimeLimit<UasEnv>,
    steps: u64,
    mut choose: impl FnMut(&UasEnv, &[f32], &mut [f32]),
) -> f64 {
    let mut obs = vec![0.0f32; env.observation_dim()];
    let mut action = vec![0.0f32; env.action_dim()];
    env.reset(Some(0), &mut obs);
    let t0 = Instant::now();
    for _ in 0..steps {
        choose(env.inner(), &obs, &mut action);
        let t = env.step(&action, &mut obs);
        if t.done() {
            env.reset(None, &mut obs);
        }
    }
    std::hint::black_box(&obs);
    t0.elapsed().as_secs_f64() * 1e9 / steps as f64
}

/// Times `steps` steps of `exp` with the straight policy and with a zero action.
pub fn env(exp: &Arc<Experiment>, steps: u64) -> EnvBench {
    let mut env = TimeLimit::new(UasEnv::new(exp.clone(), 0), exp.episode.max_steps);
    // Warm-up.
    time_steps(&mut env, steps / 10 + 1, |_, _, a| a.fill(0.0));
    let mut straight = Straight;
    let ns_per_step = time_steps(&mut env, steps, |e, o, a| straight.act(e, o, a));
    let env_ns_per_step = time_steps(&mut env, steps, |_, _, a| a.fill(0.0));
    EnvBench {
        experiment: exp.name.clone(),
        steps,
        ns_per_step,
        env_ns_per_step,
    }
}
