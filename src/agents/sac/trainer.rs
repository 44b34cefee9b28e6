//! The SAC training loop, in the order of SB3's `OffPolicyAlgorithm.learn` and CleanRL's
//! `sac_continuous_action.py`: each vector step, actions for every environment (uniformly
//! random before `learning_starts`, then sampled from the actor) → step → store the
//! transitions; every `train_freq` vector steps once learning has started, `gradient_steps`
//! gradient steps (`update.rs`). One iteration is `iteration_steps` vector steps and one
//! training-log row.

use std::collections::VecDeque;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

use crate::agents::Trainer as _;
use crate::agents::algorithm::TrainSetup;
use crate::agents::checkpoint::RolloutState;
use crate::agents::log::{self, CoreMetrics, LogRow, Metric, RECENT_EPISODES};
use crate::agents::network::Networks;
use crate::agents::nn::flat;
use crate::agents::nn::team;
use crate::agents::sac::autodiff::Autodiff;
use crate::agents::sac::checkpoint::{self, FORMAT_VERSION, ReplayRef, SacState};
use crate::agents::sac::config::{Gradient, SacConfig};
use crate::agents::sac::log::{METRICS, SacMetrics};
use crate::agents::sac::networks::SacParams;
use crate::agents::sac::replay::ReplayBuffer;
use crate::agents::sac::update::{
    self, Batch, CHUNKS, Gradients, Noise, Optimizers, StepSettings, StepStats, StepTimings,
};
use crate::agents::trainer::Profile;
use crate::error::{Error, Result};
use crate::sim::scenario::Scenario;
use crate::sim::vec_env::{EpisodeStats, VecEnv};
use crate::sim::{MadeEnv, make_training_env};

/// Where the time of training goes (for `workbench bench train`).
#[derive(Debug, Clone, Copy, Default)]
pub struct Timings {
    /// The gradient steps' phases.
    pub steps: StepTimings,
    /// Stepping the environments.
    pub env: Duration,
    /// Action selection and storing transitions.
    pub inference: Duration,
    /// Sampling batches and the gradient steps.
    pub update: Duration,
    /// Sampling batches and their draws.
    pub sample: Duration,
    /// Decisions made.
    pub decisions: u64,
    /// Gradient steps taken.
    pub gradient_steps: u64,
}

/// A SAC run in progress.
pub struct SacTrainer {
    exp: Arc<Scenario>,
    cfg: SacConfig,
    networks: Networks,
    total_timesteps: u64,
    threads: usize,
    params: SacParams,
    optim: Optimizers,
    buffer: ReplayBuffer,
    envs: VecEnv<MadeEnv>,
    rng: Pcg64Mcg,
    seed: u64,
    iteration: usize,
    global_step: u64,
    gradient_steps: u64,
    wall_before: f64,
    conflict_steps: Option<u64>,
    started: Instant,
    recent: VecDeque<EpisodeStats>,
    /// The replay file last written, and the step it holds (a checkpoint at the same step
    /// does not write it again).
    written: Mutex<Option<(std::path::PathBuf, u64, ReplayRef)>>,
    /// Where the time went so far.
    pub timings: Timings,
}

/// The environments' seed of a run (`seed + i` for environment `i`).
fn env_seed(seed: u64) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

/// Refuses a replay buffer that would not fit in the memory available now, with the figure.
pub fn check_memory(cfg: &SacConfig, obs_dim: usize, act_dim: usize) -> Result<()> {
    let need = cfg.buffer_bytes(obs_dim, act_dim);
    if let Some(avail) = available_memory()
        && need > avail
    {
        return Err(Error::Invalid {
            origin: "the experiment".into(),
            field: "algorithm.sac.buffer_size".into(),
            message: format!(
                "a buffer of {} transitions takes {:.1} GB when full; this machine has {:.1} GB available",
                cfg.buffer_size,
                need as f64 / 1e9,
                avail as f64 / 1e9
            ),
        });
    }
    Ok(())
}

/// `MemAvailable` of `/proc/meminfo`, in bytes (None where there is no such file).
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

impl SacTrainer {
    /// A fresh run of `setup` with `seed`.
    pub fn new(setup: &TrainSetup, seed: u64) -> Result<Self> {
        let cfg = setup.algorithm.sac();
        let (d, a) = (
            setup.scenario.observation_dim(),
            setup.scenario.action_dim(),
        );
        check_memory(&cfg, d, a)?;
        // The networks' init has its own stream, apart from actions and batches.
        let mut init = Pcg64Mcg::seed_from_u64(seed ^ 0x5AC0_0000_0000_0001);
        let params = SacParams::new(d, a, &setup.networks, cfg.ent_coef, &mut init);
        let envs = VecEnv::new(cfg.num_envs, env_seed(seed), |s| {
            make_training_env(&setup.scenario, s)
        });
        Ok(SacTrainer {
            exp: setup.scenario.clone(),
            optim: Optimizers::new(cfg.adam_eps),
            buffer: ReplayBuffer::new(cfg.buffer_size, d, a),
            cfg,
            networks: setup.networks.clone(),
            total_timesteps: setup.total_timesteps,
            threads: setup.threads,
            params,
            envs,
            rng: Pcg64Mcg::seed_from_u64(seed),
            seed,
            iteration: 0,
            global_step: 0,
            gradient_steps: 0,
            wall_before: 0.0,
            conflict_steps: Some(0),
            started: Instant::now(),
            recent: VecDeque::with_capacity(RECENT_EPISODES),
            written: Mutex::new(None),
            timings: Timings::default(),
        })
    }

    /// Continues the run saved in `path` with its replay buffer, bit for bit as an
    /// uninterrupted run.
    pub fn resume(setup: &TrainSetup, path: &Path) -> Result<Self> {
        let cfg = setup.algorithm.sac();
        let ck = checkpoint::load_with(path, &setup.scenario, cfg.adam_eps)?;
        let fail = |m: String| Error::Checkpoint {
            path: path.to_path_buf(),
            message: m,
        };
        if ck.state.networks != setup.networks {
            return Err(fail(format!(
                "networks {:?} differ from the experiment's [network] {:?}",
                ck.state.networks, setup.networks
            )));
        }
        if ck.state.rollout.envs.len() != cfg.num_envs {
            return Err(fail(format!(
                "trained with {} environments, the experiment has sac.num_envs = {}",
                ck.state.rollout.envs.len(),
                cfg.num_envs
            )));
        }
        let Some(replay) = &ck.state.replay else {
            return Err(fail(
                "a policy-only checkpoint (no replay buffer): it evaluates, but a run \
                 continues from the run's checkpoint.ckpt"
                    .into(),
            ));
        };
        let (d, a) = (ck.state.obs_dim, ck.state.act_dim);
        check_memory(&cfg, d, a)?;
        let file = path.with_file_name(&replay.file);
        let buffer = ReplayBuffer::load(&file, replay.crc32, cfg.buffer_size, d, a)?;
        let mut envs = VecEnv::new(cfg.num_envs, env_seed(ck.state.seed), |s| {
            make_training_env(&setup.scenario, s)
        });
        let (_, recent) = ck.state.rollout.restore(&mut envs).map_err(fail)?;
        let s = ck.state;
        Ok(SacTrainer {
            exp: setup.scenario.clone(),
            cfg,
            networks: setup.networks.clone(),
            total_timesteps: setup.total_timesteps,
            threads: setup.threads,
            params: ck.params,
            optim: ck.optim,
            buffer,
            envs,
            rng: s.rng,
            seed: s.seed,
            iteration: s.iteration,
            global_step: s.global_step,
            gradient_steps: s.gradient_steps,
            wall_before: s.wall_time_s,
            conflict_steps: s.conflict_steps,
            started: Instant::now(),
            recent,
            written: Mutex::new(None),
            timings: Timings::default(),
        })
    }

    /// The SAC schedule.
    pub fn config(&self) -> &SacConfig {
        &self.cfg
    }

    /// The networks as trained so far.
    pub fn params(&self) -> &SacParams {
        &self.params
    }

    /// The replay buffer.
    pub fn buffer(&self) -> &ReplayBuffer {
        &self.buffer
    }

    fn settings(&self) -> StepSettings {
        let c = &self.cfg;
        StepSettings {
            gamma: c.gamma as f32,
            log_std_min: c.log_std_min as f32,
            log_std_max: c.log_std_max as f32,
            lr: c.learning_rate,
            autotune: c.autotune,
            target_entropy: c.target_entropy(self.envs.action_dim()) as f32,
            tau: c.tau as f32,
        }
    }

    /// The actions of every environment for the current observations: uniform in [−1, 1]
    /// before learning starts, else `tanh(μ + σ·ε)` from one batched actor pass.
    fn choose_actions(&mut self, actions: &mut [f32]) {
        let (n, a) = (self.envs.len(), self.envs.action_dim());
        if self.global_step < self.cfg.learning_starts {
            for v in actions.iter_mut() {
                *v = self.rng.random_range(-1.0f32..=1.0);
            }
            return;
        }
        let out = flat::forward_rows(
            &self.params.actor,
            self.networks.actor.activation,
            &self.envs.obs,
            n,
        );
        let eps: Vec<f32> = (0..n * a)
            .map(|_| StandardNormal.sample(&mut self.rng))
            .collect();
        let s = update::squashed_sample(
            &out,
            &eps,
            a,
            self.cfg.log_std_min as f32,
            self.cfg.log_std_max as f32,
        );
        actions.copy_from_slice(&s.action);
    }

    /// One iteration: `iteration_steps` vector steps (fewer at the end of the budget) with
    /// their gradient steps, and its log row.
    fn run_iteration(&mut self) -> Result<LogRow> {
        let it_start = Instant::now();
        let step0 = self.global_step;
        let (n, d, a) = (
            self.envs.len(),
            self.envs.observation_dim(),
            self.envs.action_dim(),
        );
        let settings = self.settings();
        let mut reference =
            (self.cfg.gradient == Gradient::Autodiff).then(|| Autodiff::new(&self.networks));
        let mut sums = [0.0f64; 5];
        let mut last_alpha = f64::NAN;
        let mut steps_taken = 0u64;
        let mut actions = vec![0.0f32; n * a];
        let mut obs = self.envs.obs.clone();
        let mut batch = Batch::default();
        let threads = self.threads.clamp(1, CHUNKS);
        let result: Result<()> = team::with_team(threads, |team| {
            for _ in 0..self.cfg.iteration_steps {
                if self.global_step >= self.total_timesteps {
                    break;
                }
                self.envs.set_training_progress(
                    self.global_step as f64 / self.total_timesteps.max(1) as f64,
                );
                let t0 = Instant::now();
                self.choose_actions(&mut actions);
                let t1 = Instant::now();
                self.envs.step(&actions);
                let t2 = Instant::now();
                self.timings.env += t2 - t1;
                if let Some(c) = &mut self.conflict_steps {
                    *c += self.envs.conflicts.iter().filter(|&&c| c).count() as u64;
                }
                for i in 0..n {
                    let done = self.envs.terminated[i] || self.envs.truncated[i];
                    let next = if done {
                        &self.envs.final_obs[i * d..(i + 1) * d]
                    } else {
                        &self.envs.obs[i * d..(i + 1) * d]
                    };
                    self.buffer.push(
                        &obs[i * d..(i + 1) * d],
                        &actions[i * a..(i + 1) * a],
                        self.envs.rewards[i],
                        next,
                        self.envs.terminated[i],
                    );
                }
                obs.copy_from_slice(&self.envs.obs);
                for e in self.envs.drain_finished() {
                    log::remember(&mut self.recent, e);
                }
                self.global_step += n as u64;
                self.timings.decisions += n as u64;
                let vector_steps = self.global_step / n as u64;
                self.timings.inference += (t1 - t0) + t2.elapsed();
                if self.global_step <= self.cfg.learning_starts
                    || !vector_steps.is_multiple_of(self.cfg.train_freq as u64)
                {
                    continue;
                }
                let t3 = Instant::now();
                for _ in 0..self.cfg.gradient_steps {
                    let ts = Instant::now();
                    self.buffer
                        .sample(self.cfg.batch_size, &mut self.rng, &mut batch);
                    let m = batch.len();
                    let mut draw = |k: usize| -> Vec<f32> {
                        (0..k)
                            .map(|_| StandardNormal.sample(&mut self.rng))
                            .collect()
                    };
                    let noise = Noise {
                        eps: draw(m * a),
                        eps_next: draw(m * a),
                    };
                    self.timings.sample += ts.elapsed();
                    self.gradient_steps += 1;
                    let polyak_now = self
                        .gradient_steps
                        .is_multiple_of(self.cfg.target_update_interval as u64);
                    let stats: StepStats = update::gradient_step(
                        &mut self.params,
                        &mut self.optim,
                        &self.networks,
                        &batch,
                        &noise,
                        &settings,
                        polyak_now,
                        team,
                        reference.as_mut().map(|r| r as &mut dyn Gradients),
                        &mut self.timings.steps,
                    );
                    if !(stats.qf_loss.is_finite() && stats.actor_loss.is_finite()) {
                        return Err(Error::Runtime(format!(
                            "non-finite loss at gradient step {} (step {}): the update diverged \
                             (check sac.learning_rate and the reward scale)",
                            self.gradient_steps, self.global_step
                        )));
                    }
                    sums[0] += stats.qf_loss;
                    sums[1] += stats.actor_loss;
                    sums[2] += stats.alpha_loss;
                    sums[3] += stats.entropy;
                    sums[4] += stats.q_mean;
                    last_alpha = stats.alpha;
                    steps_taken += 1;
                    self.timings.gradient_steps += 1;
                }
                self.timings.update += t3.elapsed();
            }
            Ok(())
        });
        result?;
        self.iteration += 1;
        let k = steps_taken as f64;
        let mean = |s: f64| if steps_taken == 0 { f64::NAN } else { s / k };
        let core = CoreMetrics::of(
            &self.recent,
            self.wall_time_s(),
            (self.global_step - step0) as f64 / it_start.elapsed().as_secs_f64(),
            self.conflict_steps,
        );
        let own = SacMetrics {
            qf_loss: mean(sums[0]),
            actor_loss: mean(sums[1]),
            alpha: last_alpha,
            alpha_loss: mean(sums[2]),
            entropy_estimate: mean(sums[3]),
            q_mean: mean(sums[4]),
            gradient_steps: self.gradient_steps as f64,
            replay_size: self.buffer.len() as f64,
        };
        Ok(LogRow::new(self.global_step, core, METRICS, own.values()))
    }

    fn state(&self, replay: Option<ReplayRef>) -> SacState {
        SacState {
            format_version: FORMAT_VERSION,
            algorithm: "sac".into(),
            experiment: self.exp.name.clone(),
            obs_dim: self.exp.observation_dim(),
            act_dim: self.exp.action_dim(),
            networks: self.networks.clone(),
            log_std_clamp: [self.cfg.log_std_min as f32, self.cfg.log_std_max as f32],
            seed: self.seed,
            iteration: self.iteration,
            global_step: self.global_step,
            gradient_steps: self.gradient_steps,
            wall_time_s: self.wall_time_s(),
            conflict_steps: self.conflict_steps,
            rng: self.rng.clone(),
            rollout: RolloutState::capture(&self.envs, &self.envs.obs, &self.recent),
            replay,
        }
    }

    /// The resumable checkpoint: the replay file first (unless this step's is written
    /// already), then the checkpoint naming it, then the older replay files of this
    /// checkpoint are removed — a kill at any point leaves a checkpoint and the buffer it
    /// names.
    fn write_checkpoint(&self, path: &Path) -> Result<()> {
        let replay_file = checkpoint::replay_path(path, self.global_step);
        let mut written = self.written.lock().expect("replay bookkeeping");
        let reference = match &*written {
            Some((p, step, r)) if *p == replay_file && *step == self.global_step && p.is_file() => {
                r.clone()
            }
            _ => {
                let crc32 = self.buffer.save(&replay_file)?;
                let r = ReplayRef {
                    file: replay_file
                        .file_name()
                        .expect("a file name")
                        .to_string_lossy()
                        .into_owned(),
                    rows: self.buffer.len(),
                    crc32,
                };
                *written = Some((replay_file.clone(), self.global_step, r.clone()));
                r
            }
        };
        checkpoint::save(
            path,
            &self.state(Some(reference.clone())),
            &self.params,
            &self.optim,
        )?;
        // Older buffers of this checkpoint.
        if let (Some(dir), Some(name)) = (path.parent(), path.file_name()) {
            let prefix = format!("{}.replay-", name.to_string_lossy());
            let dir = if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            };
            if let Ok(entries) = std::fs::read_dir(dir) {
                for e in entries.flatten() {
                    let n = e.file_name().to_string_lossy().into_owned();
                    if n.starts_with(&prefix) && n != reference.file {
                        let _ = std::fs::remove_file(e.path());
                    }
                }
            }
        }
        Ok(())
    }
}

impl crate::agents::Trainer for SacTrainer {
    fn iterate(&mut self) -> Result<LogRow> {
        self.run_iteration()
    }
    fn metrics(&self) -> &'static [Metric] {
        METRICS
    }
    fn seed(&self) -> u64 {
        self.seed
    }
    fn iteration(&self) -> usize {
        self.iteration
    }
    fn global_step(&self) -> u64 {
        self.global_step
    }
    fn total_timesteps(&self) -> u64 {
        self.total_timesteps
    }
    fn wall_time_s(&self) -> f64 {
        self.wall_before + self.started.elapsed().as_secs_f64()
    }
    fn save(&self, path: &Path) -> Result<()> {
        self.write_checkpoint(path)
    }
    fn save_policy(&self, path: &Path) -> Result<()> {
        checkpoint::save(path, &self.state(None), &self.params, &self.optim)
    }
    fn policy(&self) -> Box<dyn crate::agents::Policy + Send> {
        Box::new(crate::agents::sac::policy::SacPolicy::new(
            &self.params.actor,
            self.networks.actor.activation,
            self.cfg.log_std_min as f32,
            self.cfg.log_std_max as f32,
        ))
    }
    fn profile(&self) -> Profile {
        let (t, c) = (&self.timings, &self.cfg);
        Profile {
            schedule: format!(
                "{} envs, batch {}, train every {} vector steps, {} gradient steps, {} gradient",
                c.num_envs,
                c.batch_size,
                c.train_freq,
                c.gradient_steps,
                match c.gradient {
                    Gradient::Fast => "fast",
                    Gradient::Autodiff => "autodiff",
                }
            ),
            threads: self.threads.clamp(1, CHUNKS),
            env: t.env,
            inference: t.inference,
            update: t.update,
            decisions: t.decisions,
            update_units: t.gradient_steps,
            update_unit: "gradient step",
            phases: vec![
                ("sample", t.sample),
                ("critic gradient", t.steps.critic),
                ("actor gradient", t.steps.actor),
                ("optimizer", t.steps.optimizer),
            ],
            flops_per_unit: Some(update::step_flops(&self.params, c.batch_size)),
            memory: Some(format!(
                "replay buffer {:.1} MB when full ({} transitions × {} B); {:.1} MB held now",
                c.buffer_bytes(self.params.obs_dim(), self.params.act_dim()) as f64 / 1e6,
                c.buffer_size,
                crate::agents::sac::config::transition_bytes(
                    self.params.obs_dim(),
                    self.params.act_dim()
                ),
                self.buffer.len() as f64
                    * crate::agents::sac::config::transition_bytes(
                        self.params.obs_dim(),
                        self.params.act_dim()
                    ) as f64
                    / 1e6
            )),
        }
    }
    fn reset_profile(&mut self) {
        self.timings = Timings::default();
    }
}
