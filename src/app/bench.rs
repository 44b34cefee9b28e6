//! `workbench bench env`: environment steps per second, single thread, per experiment, with
//! the `straight` policy (episodes auto-reset through the time limit).

use std::sync::Arc;
use std::time::Instant;

use crate::agents::{Policy, Straight};
use crate::experiment::Experiment;
use crate::sim::{Env, MadeEnv, UasEnv, make_env};

/// Result of one environment benchmark (a multi-agent scenario's per aircraft-step).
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

/// Times multi-agent steps until `aircraft_steps` aircraft-steps (one aircraft flying one
/// step) are done, each flying aircraft choosing with `choose`; nanoseconds per
/// aircraft-step.
fn time_multi_steps(
    env: &mut crate::sim::MultiEnv,
    aircraft_steps: u64,
    mut choose: impl FnMut(&UasEnv, &[f32], &mut [f32]),
) -> f64 {
    let a = env.action_dim();
    let mut actions = vec![0.0f32; env.aircraft_count() * a];
    env.reset(Some(0));
    let mut done = 0u64;
    let t0 = Instant::now();
    while done < aircraft_steps {
        for k in 0..env.aircraft_count() {
            if env.flying(k) {
                choose(
                    env.aircraft(k),
                    env.observation(k),
                    &mut actions[k * a..(k + 1) * a],
                );
                done += 1;
            }
        }
        env.step(&actions);
        if env.done() {
            env.reset(None);
        }
    }
    std::hint::black_box(&actions);
    t0.elapsed().as_secs_f64() * 1e9 / done as f64
}

/// Times `steps` steps of `exp` with the straight policy and with a zero action (for a
/// multi-agent scenario, `steps` aircraft-steps, timed per aircraft-step).
pub fn env(exp: &Arc<Experiment>, steps: u64) -> EnvBench {
    if exp.scenario.is_multi() {
        let mut env = crate::sim::MultiEnv::new(exp.scenario.clone(), 0);
        time_multi_steps(&mut env, steps / 10 + 1, |_, _, a| a.fill(0.0));
        let mut straight = Straight;
        let ns_per_step = time_multi_steps(&mut env, steps, |e, o, a| straight.act(e, o, a));
        let env_ns_per_step = time_multi_steps(&mut env, steps, |_, _, a| a.fill(0.0));
        return EnvBench {
            experiment: exp.scenario.name.clone(),
            steps,
            ns_per_step,
            env_ns_per_step,
        };
    }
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
    /// The algorithm.
    pub algorithm: &'static str,
    /// Iterations measured.
    pub iterations: usize,
    /// Environment steps measured.
    pub steps: u64,
    /// Wall time of the measured iterations (s).
    pub wall_s: f64,
    /// Where the trainer's time went.
    pub profile: crate::agents::Profile,
    /// One decision of the trained policy through the `Policy` interface, batch 1.
    pub plain_decision_ns: f64,
    /// Writing one checkpoint (serialise, write, fsync, rename) in the system's temp folder.
    pub checkpoint_ms: f64,
    /// Mean wall time of one iteration (s).
    pub iteration_s: f64,
}

impl TrainBench {
    /// The printed report.
    pub fn report(&self) -> String {
        let p = &self.profile;
        let (env_s, inference_s, update_s) = (
            p.env.as_secs_f64(),
            p.inference.as_secs_f64(),
            p.update.as_secs_f64(),
        );
        let other = (self.wall_s - env_s - inference_s - update_s).max(0.0);
        let pct = |x: f64| 100.0 * x / self.wall_s;
        let per = |d: std::time::Duration| 1e6 * d.as_secs_f64() / p.update_units.max(1) as f64;
        let phases = p
            .phases
            .iter()
            .map(|(name, d)| format!("{name} {:.3}", per(*d)))
            .collect::<Vec<_>>()
            .join("  ");
        let report = format!(
            "experiment              {}\n\
             algorithm               {}\n\
             schedule                {}; {} iterations measured\n\
             env steps/s (end to end) {:.0}\n\
             update                  {:.2} µs per {}\n\
             rollout inference       {:.2} µs per decision\n\
             policy decision         {:.2} µs per decision (the Policy interface, batch 1)\n\
             time share              env {:.1} %  inference {:.1} %  update {:.1} %  other {:.1} %\n\
             update threads          {}\n\
             update phases           {phases}  µs per {}",
            self.experiment,
            self.algorithm,
            p.schedule,
            self.iterations,
            self.steps as f64 / self.wall_s,
            1e6 * update_s / p.update_units.max(1) as f64,
            p.update_unit,
            1e6 * inference_s / p.decisions.max(1) as f64,
            self.plain_decision_ns / 1e3,
            pct(env_s),
            pct(inference_s),
            pct(update_s),
            pct(other),
            p.threads,
            p.update_unit,
        );
        let ckpt = format!(
            "\ncheckpoint              {:.2} ms per save ({:.2} % of an iteration; every 10 iterations or 20 s by default)",
            self.checkpoint_ms,
            100.0 * self.checkpoint_ms / 1e3 / self.iteration_s
        );
        let mut extra = String::new();
        if let Some(flops) = p.flops_per_unit {
            let rate = flops * p.update_units as f64 / update_s.max(1e-12);
            extra += &format!(
                "\n{:<24}{:.3} GFLOP per {} (matrix products); {:.1} GFLOP/s in the update",
                "update arithmetic",
                flops / 1e9,
                p.update_unit,
                rate / 1e9
            );
            if let Some((peak, how)) = peak_flops() {
                extra += &format!(
                    "\n{:<24}{:.0} % of the machine's peak ({:.0} GFLOP/s: {how})",
                    "peak fraction",
                    100.0 * rate / peak,
                    peak / 1e9
                );
            }
        }
        if let Some(m) = &p.memory {
            extra += &format!("\n{:<24}{m}", "memory");
        }
        report + &ckpt + &extra
    }
}

/// The machine's peak f32 arithmetic rate and how it was reckoned: cores × the clock
/// `/proc/cpuinfo` reports × FLOP per cycle per core (32 with AVX2 and FMA — two 256-bit
/// FMA units, as on the Zen 3 cores of the development machine; 16 with AVX; 8 otherwise).
/// `None` where there is no `/proc/cpuinfo`.
pub fn peak_flops() -> Option<(f64, String)> {
    let info = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    let mhz: f64 = info
        .lines()
        .find(|l| l.starts_with("cpu MHz"))?
        .split(':')
        .nth(1)?
        .trim()
        .parse()
        .ok()?;
    let flags = info.lines().find(|l| l.starts_with("flags"))?;
    let has = |f: &str| flags.split_whitespace().any(|x| x == f);
    let per_cycle = if has("avx2") && has("fma") {
        32.0
    } else if has("avx") {
        16.0
    } else {
        8.0
    };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    Some((
        cores as f64 * mhz * 1e6 * per_cycle,
        format!("{cores} cores × {mhz:.0} MHz × {per_cycle:.0} FLOP/cycle"),
    ))
}

/// Trains `iterations` iterations (after one warm-up) with the experiment's algorithm and
/// schedule.
pub fn train(exp: &Arc<Experiment>, iterations: usize) -> crate::Result<TrainBench> {
    let setup = exp.train_setup();
    let mut t = crate::agents::new_trainer(&setup, 0)?;
    t.iterate()?;
    t.reset_profile();
    let step0 = t.global_step();
    let t0 = Instant::now();
    for _ in 0..iterations {
        t.iterate()?;
    }
    let wall_s = t0.elapsed().as_secs_f64();
    let profile = t.profile();

    // Latency of one onboard decision.
    let mut policy = t.policy();
    let mut env = make_env(&exp.scenario, 1);
    let mut obs = vec![0.0f32; env.observation_dim()];
    env.reset(Some(1), &mut obs);
    policy.begin_episode(1, crate::sim::scenario::ActionMode::Mean);
    let mut action = vec![0.0f32; env.action_dim()];
    let n = 200_000;
    let p0 = Instant::now();
    for k in 0..n {
        obs[0] += (k as f32) * 1e-9; // keep the optimiser from hoisting the call
        policy.act(env.unwrapped(), &obs, &mut action);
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
    Ok(TrainBench {
        experiment: exp.scenario.name.clone(),
        algorithm: exp.kind().name(),
        iterations,
        steps: t.global_step() - step0,
        wall_s,
        profile,
        plain_decision_ns,
        checkpoint_ms,
        iteration_s: wall_s / iterations.max(1) as f64,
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
