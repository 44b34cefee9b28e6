//! `workbench bench env`: environment steps per second, single thread, per experiment, with
//! the `straight` policy (episodes auto-reset through the time limit).

use std::sync::Arc;
use std::time::Instant;

use crate::agents::{Policy, Straight};
use crate::experiment::Experiment;
use crate::sim::{Env, MadeEnv, UasEnv, make_env};

/// Result of one environment benchmark.
#[derive(Debug, Clone)]
pub struct EnvBench {
    /// Experiment name.
    pub experiment: String,
    /// Steps timed.
    pub steps: u64,
    /// Nanoseconds per step, policy included.
    pub ns_per_step: f64,
    /// Nanoseconds per step of the environment alone (fixed zero action).
    pub env_ns_per_step: f64,
}

fn time_steps(
    env: &mut MadeEnv,
    steps: u64,
    mut choose: impl FnMut(&UasEnv, &[f32], &mut [f32]),
) -> f64 {
    let mut obs = vec![0.0f32; env.observation_dim()];
    let mut action = vec![0.0f32; env.action_dim()];
    env.reset(Some(0), &mut obs);
    let t0 = Instant::now();
    for _ in 0..steps {
        choose(env.unwrapped(), &obs, &mut action);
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
    let mut env = make_env(&exp.scenario, 0);
    // Warm-up.
    time_steps(&mut env, steps / 10 + 1, |_, _, a| a.fill(0.0));
    let mut straight = Straight;
    let ns_per_step = time_steps(&mut env, steps, |e, o, a| straight.act(e, o, a));
    let env_ns_per_step = time_steps(&mut env, steps, |_, _, a| a.fill(0.0));
    EnvBench {
        experiment: exp.scenario.name.clone(),
        steps,
        ns_per_step,
        env_ns_per_step,
    }
}

/// Result of `workbench bench train`.
#[derive(Debug, Clone)]
pub struct TrainBench {
    /// Experiment name.
    pub experiment: String,
    /// Environments.
    pub num_envs: usize,
    /// Samples per rollout.
    pub batch: usize,
    /// Samples per minibatch.
    pub minibatch: usize,
    /// Epochs per update.
    pub epochs: usize,
    /// Iterations measured.
    pub iterations: usize,
    /// Environment steps measured.
    pub steps: u64,
    /// Wall time of the measured iterations (s).
    pub wall_s: f64,
    /// Of which stepping environments (s).
    pub env_s: f64,
    /// Of which rollout inference (s).
    pub inference_s: f64,
    /// Of which the update (s).
    pub update_s: f64,
    /// Rollout decisions.
    pub decisions: u64,
    /// Samples × epochs of the updates.
    pub samples_epochs: u64,
    /// Threads of the update.
    pub threads: usize,
    /// The update's phases.
    pub phases: crate::agents::ppo::update::UpdateTimings,
    /// One plain-Rust actor forward pass (normalise + MLP), batch 1.
    pub plain_decision_ns: f64,
    /// Writing one checkpoint (serialise, write, fsync, rename) in the system's temp folder.
    pub checkpoint_ms: f64,
    /// Mean wall time of one iteration (s).
    pub iteration_s: f64,
}

impl TrainBench {
    /// The printed report.
    pub fn report(&self) -> String {
        let other = (self.wall_s - self.env_s - self.inference_s - self.update_s).max(0.0);
        let pct = |x: f64| 100.0 * x / self.wall_s;
        let per =
            |d: std::time::Duration| 1e6 * d.as_secs_f64() / self.samples_epochs.max(1) as f64;
        let p = &self.phases;
        let phases = format!(
            "\nupdate phases           gather {:.3}  gradient {:.3} (forward {:.3} + backward {:.3} thread-µs)  clip {:.3}  optimizer {:.3}  µs per sample per epoch",
            per(p.gather),
            per(p.gradient),
            per(p.forward),
            per(p.backward),
            per(p.clip),
            per(p.optimizer),
        );
        let threads = format!("\nupdate threads          {}", self.threads);
        let report = format!(
            "experiment              {}\n\
             schedule                {} envs, batch {}, minibatch {}, {} epochs; {} iterations measured\n\
             env steps/s (end to end) {:.0}\n\
             update                  {:.2} µs per sample per epoch\n\
             rollout inference       {:.2} µs per decision (actor + critic + sampling)\n\
             plain forward pass      {:.2} µs per decision (normalise + actor, batch 1)\n\
             time share              env {:.1} %  inference {:.1} %  update {:.1} %  other {:.1} %",
            self.experiment,
            self.num_envs,
            self.batch,
            self.minibatch,
            self.epochs,
            self.iterations,
            self.steps as f64 / self.wall_s,
            1e6 * self.update_s / self.samples_epochs.max(1) as f64,
            1e6 * self.inference_s / self.decisions.max(1) as f64,
            self.plain_decision_ns / 1e3,
            pct(self.env_s),
            pct(self.inference_s),
            pct(self.update_s),
            pct(other),
        );
        let ckpt = format!(
            "\ncheckpoint              {:.2} ms per save ({:.2} % of an iteration; every 10 iterations or 20 s by default)",
            self.checkpoint_ms,
            100.0 * self.checkpoint_ms / 1e3 / self.iteration_s
        );
        report + &threads + &phases + &ckpt
    }
}

/// Trains `iterations` PPO iterations (after one warm-up) with the experiment's schedule.
pub fn train(exp: &Arc<Experiment>, iterations: usize) -> crate::Result<TrainBench> {
    use crate::agents::ppo::{Timings, Trainer};
    let setup = exp.train_setup();
    let mut t = Trainer::new(&setup, 0);
    t.iterate()?;
    t.timings = Timings::default();
    let step0 = t.global_step();
    let t0 = Instant::now();
    for _ in 0..iterations {
        t.iterate()?;
    }
    let wall_s = t0.elapsed().as_secs_f64();
    let tm = t.timings;

    // Latency of one onboard decision.
    let mut policy = t.policy();
    let mut env = make_env(&exp.scenario, 1);
    let mut obs = vec![0.0f32; env.observation_dim()];
    env.reset(Some(1), &mut obs);
    let mut action = vec![0.0f32; env.action_dim()];
    let n = 200_000;
    let p0 = Instant::now();
    for k in 0..n {
        obs[0] += (k as f32) * 1e-9; // keep the optimiser from hoisting the call
        policy.mean_action(&obs, &mut action);
        std::hint::black_box(&action);
    }
    let plain_decision_ns = p0.elapsed().as_secs_f64() * 1e9 / n as f64;

    let tmp = tempfile::tempdir().map_err(|e| crate::Error::io(std::env::temp_dir(), e))?;
    let path = tmp.path().join("bench.ckpt");
    let saves = 20;
    let c0 = Instant::now();
    for _ in 0..saves {
        t.save(&path)?;
    }
    let checkpoint_ms = c0.elapsed().as_secs_f64() * 1e3 / saves as f64;
    let cfg = t.config();
    Ok(TrainBench {
        experiment: exp.scenario.name.clone(),
        num_envs: cfg.num_envs,
        batch: cfg.batch_size(),
        minibatch: cfg.minibatch_size(),
        epochs: cfg.update_epochs,
        iterations,
        steps: t.global_step() - step0,
        wall_s,
        env_s: tm.env.as_secs_f64(),
        inference_s: tm.inference.as_secs_f64(),
        checkpoint_ms,
        iteration_s: wall_s / iterations.max(1) as f64,
        update_s: tm.update.as_secs_f64(),
        decisions: tm.decisions,
        samples_epochs: tm.samples_epochs,
        threads: setup.threads,
        phases: tm.phases,
        plain_decision_ns,
    })
}

/// Result of `workbench bench record`.
#[derive(Debug, Clone)]
pub struct RecordBench {
    /// Experiment name.
    pub experiment: String,
    /// Episodes recorded step by step.
    pub episodes: usize,
    /// Simulation steps recorded (rows of the per-step entities).
    pub steps: usize,
    /// Size of the written `.rrd`.
    pub bytes: u64,
    /// Median wall time to write it (create, log every episode, finish), seconds.
    pub write_s: f64,
}

impl RecordBench {
    /// Human-readable report.
    pub fn report(&self) -> String {
        format!(
            "{}: {} episodes, {} steps recorded step by step\n\
             .rrd size     {:>9.2} MB ({:.0} bytes per step)\n\
             write time    {:>9.3} s  ({:.2} µs per step)",
            self.experiment,
            self.episodes,
            self.steps,
            self.bytes as f64 / 1e6,
            self.bytes as f64 / self.steps.max(1) as f64,
            self.write_s,
            self.write_s * 1e6 / self.steps.max(1) as f64,
        )
    }
}

/// Flies `exp`'s test protocol with `policy` (not timed), then writes its evaluation
/// recording `repeats` times to a temporary folder, timing each write.
pub fn record(
    exp: &Arc<Experiment>,
    policy: &mut dyn Policy,
    repeats: usize,
) -> crate::Result<RecordBench> {
    use crate::app::recording::Recorder;
    let (_, episodes) = crate::protocol::evaluate(exp, policy);
    let dir = tempfile::tempdir().map_err(|e| crate::Error::io(std::env::temp_dir(), e))?;
    let path = dir.path().join("eval.rrd");
    let mut times = Vec::with_capacity(repeats);
    let mut bytes = 0;
    for _ in 0..repeats {
        let t0 = Instant::now();
        let mut rec = Recorder::create(&path, exp, false, &Default::default())?;
        rec.log_episodes(exp, &episodes)?;
        rec.finish()?;
        times.push(t0.elapsed().as_secs_f64());
        bytes = std::fs::metadata(&path)
            .map_err(|e| crate::Error::io(&path, e))?
            .len();
    }
    times.sort_by(f64::total_cmp);
    Ok(RecordBench {
        experiment: exp.scenario.name.clone(),
        episodes: episodes.len(),
        steps: episodes.iter().map(|e| e.trajectory.ownship.len()).sum(),
        bytes,
        write_s: times[times.len() / 2],
    })
}
