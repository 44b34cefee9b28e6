//! The PPO training loop, in the order of CleanRL's `ppo_continuous_action.py`:
//! rollout with the plain-Rust policy over N vectorised environments → GAE → epochs of
//! minibatch updates on burn → copy the weights back into the plain policy → log.

use std::collections::VecDeque;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use burn::prelude::*;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

use crate::agents::Trainer as _;
use crate::agents::algorithm::TrainSetup;
use crate::agents::log::{self, CoreMetrics, LogRow, Metric, RECENT_EPISODES};
use crate::agents::nn::adam::Adam;
use crate::agents::nn::flat::{self, MlpParams};
use crate::agents::ppo::checkpoint::{self, FORMAT_VERSION, RolloutState, TrainerState};
use crate::agents::ppo::config::PpoConfig;
use crate::agents::ppo::envs::Envs;
use crate::agents::ppo::gae::{GaeInput, gae};
use crate::agents::ppo::gaussian;
use crate::agents::ppo::lagrangian::{self, LagrangianConfig, Multiplier};
use crate::agents::ppo::log::{METRICS, PpoMetrics};
use crate::agents::ppo::mappo::CriticInput;
use crate::agents::ppo::network::{ActorCritic, PlainActorCritic};
use crate::agents::ppo::normalizer::{ObsNormalizer, RewardScaler};
use crate::agents::ppo::update::{self, Batch, UpdateTimings};
use crate::agents::trainer::Profile;
use crate::error::{Error, Result};
use crate::sim::scenario::Scenario;
use crate::sim::vec_env::EpisodeStats;

/// Where the time of training goes (for `workbench bench train`).
#[derive(Debug, Clone, Copy, Default)]
pub struct Timings {
    /// The update's phases.
    pub phases: UpdateTimings,
    /// Stepping the environments.
    pub env: Duration,
    /// Policy and value passes of the rollout, action sampling, bookkeeping.
    pub inference: Duration,
    /// The PPO update.
    pub update: Duration,
    /// Rollout decisions made.
    pub decisions: u64,
    /// Samples × epochs the update went through.
    pub samples_epochs: u64,
}

/// A PPO run in progress.
pub struct PpoTrainer {
    exp: Arc<Scenario>,
    cfg: PpoConfig,
    /// PPO-Lagrangian's own schedule (`None`: plain PPO).
    lag: Option<LagrangianConfig>,
    /// MAPPO: what the centralised critic reads (`None`: the critic reads the observation).
    mappo: Option<CriticInput>,
    /// The registry name of the algorithm (`ppo`, `ppo_lagrangian`, `mappo`).
    algorithm: &'static str,
    /// Environment steps of the whole run.
    total_timesteps: u64,
    /// Threads of the update.
    threads: usize,
    /// The networks' shapes.
    networks: crate::agents::network::Networks,
    model: ActorCritic,
    optim: Adam,
    plain: PlainActorCritic,
    envs: Envs,
    /// Normalisers, generator and counters: what a checkpoint carries besides tensors.
    p: Progress,
    started: Instant,
    recent: VecDeque<EpisodeStats>,
    /// Normalised current observations, `num_envs × obs_dim`.
    next_obs: Vec<f32>,
    /// Where the time went so far.
    pub timings: Timings,
}

/// A rollout's costs (PPO-Lagrangian).
struct CostRollout {
    /// GAE cost advantages.
    advantages: Vec<f32>,
    /// Conflict steps of each episode that finished in the rollout.
    episode_costs: Vec<u32>,
}

/// What a run has accumulated besides its networks: fresh for a new run, read from the
/// checkpoint when resuming.
struct Progress {
    obs_norm: ObsNormalizer,
    reward_scaler: RewardScaler,
    rng: Pcg64Mcg,
    seed: u64,
    iteration: usize,
    global_step: u64,
    wall_before: f64,
    /// Conflict steps met in training so far (`None`: resumed from a checkpoint that did
    /// not count them).
    conflict_steps: Option<u64>,
    /// PPO-Lagrangian's multiplier.
    multiplier: Option<Multiplier>,
}

fn new_optimizer(cfg: &PpoConfig) -> Adam {
    Adam::new(cfg.adam_eps as f32)
}

/// Width of the critic's input: the observation's, or for MAPPO its own
/// ([`CriticInput::width`] over the scenario's global state).
fn critic_dim(setup: &TrainSetup) -> usize {
    let d = setup.scenario.observation_dim();
    match setup.algorithm.mappo() {
        Some(m) => m.critic_input.width(d, setup.scenario.global_state_dim()),
        None => d,
    }
}

/// The environments' seed for iteration `it` (a resumed run's environments are then put
/// back mid-episode from a format-4 checkpoint, or start fresh episodes from an older one).
fn env_seed(seed: u64, iteration: usize) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(iteration as u64)
}

impl PpoTrainer {
    /// A fresh run of `setup` with `seed`.
    pub fn new(setup: &TrainSetup, seed: u64) -> Self {
        let (cfg, lag) = setup.algorithm.ppo_schedule();
        let device = Device::flex().autodiff();
        let exp = setup.scenario.clone();
        let (d, a) = (exp.observation_dim(), exp.action_dim());
        // The networks' init has its own stream, apart from action sampling and shuffling.
        let model = ActorCritic::with_critic_input(
            d,
            critic_dim(setup),
            a,
            &setup.networks,
            cfg.log_std_init,
            seed ^ 0x1A17_0000_0000_0001,
            lag.is_some(),
            &device,
        );
        let optim = new_optimizer(&cfg);
        let (sort, cpa) = cfg.slot_stages(&exp);
        let obs_norm = ObsNormalizer::new(d, cfg.normalize_obs, cfg.obs_clip).behind(sort, cpa);
        let reward_scaler = RewardScaler::new(
            cfg.num_envs,
            cfg.normalize_reward,
            cfg.reward_clip,
            cfg.gamma,
        );
        let progress = Progress {
            obs_norm,
            reward_scaler,
            rng: Pcg64Mcg::seed_from_u64(seed),
            seed,
            iteration: 0,
            global_step: 0,
            wall_before: 0.0,
            conflict_steps: Some(0),
            multiplier: lag.map(|l| Multiplier::new(l.lambda_init)),
        };
        Self::assemble(setup, model, optim, progress, true)
    }

    /// Continues the run saved in `path`: model, optimizer, normalisers, RNG, step count,
    /// log and (checkpoint format 4 on) every environment's episode continue — a single
    /// ownship's or every multi-agent episode in flight — so the run goes on bit for bit as
    /// an uninterrupted one. From formats 1–3 the environments start fresh episodes (their
    /// seed mixes the run seed and the iteration).
    pub fn resume(setup: &TrainSetup, path: &Path) -> Result<Self> {
        let (cfg, lag) = setup.algorithm.ppo_schedule();
        let cfg = &cfg;
        let device = Device::flex().autodiff();
        let ck = checkpoint::load(path, &setup.scenario, &device)?;
        let trained = ck.model.shapes();
        let (have, want) = (ck.model.critic.d_in(), critic_dim(setup));
        if have != want {
            return Err(Error::Checkpoint {
                path: path.to_path_buf(),
                message: format!(
                    "its critic reads {have} values, this experiment's {} critic {want} \
                     (algorithm.mappo.critic_input, or the number of aircraft and intruders)",
                    setup.algorithm.kind.name()
                ),
            });
        }
        if trained != setup.networks {
            return Err(Error::Checkpoint {
                path: path.to_path_buf(),
                message: format!(
                    "networks {trained:?} differ from the experiment's [network] {:?}",
                    setup.networks
                ),
            });
        }
        let trained = (ck.state.obs_norm.sort, ck.state.obs_norm.closest_approach);
        let asked = cfg.slot_stages(&setup.scenario);
        if trained != asked {
            return Err(Error::Checkpoint {
                path: path.to_path_buf(),
                message: format!(
                    "trained with the intruder-slot stages (sort, closest approach) \
                     {trained:?}, the experiment's algorithm.ppo.intruder_slots and \
                     algorithm.ppo.intruder_features ask for {asked:?}"
                ),
            });
        }
        if ck.state.reward_scaler.returns.len() != cfg.num_envs {
            return Err(Error::Checkpoint {
                path: path.to_path_buf(),
                message: format!(
                    "trained with {} environments, the experiment has ppo.num_envs = {}",
                    ck.state.reward_scaler.returns.len(),
                    cfg.num_envs
                ),
            });
        }
        let optim = ck.restore_optimizer(new_optimizer(cfg), path)?;
        let s = ck.state.clone();
        let progress = Progress {
            obs_norm: s.obs_norm,
            reward_scaler: s.reward_scaler,
            rng: s.rng,
            seed: s.seed,
            iteration: s.iteration,
            global_step: s.global_step,
            wall_before: s.wall_time_s,
            conflict_steps: s.conflict_steps,
            multiplier: s.multiplier,
        };
        if progress.multiplier.is_some() != lag.is_some() {
            return Err(Error::Checkpoint {
                path: path.to_path_buf(),
                message: "the checkpoint's Lagrange multiplier does not match the algorithm".into(),
            });
        }
        let mut t = Self::assemble(setup, ck.model, optim, progress, s.rollout.is_none());
        if let Some(r) = &s.rollout {
            t.restore_rollout(r).map_err(|message| Error::Checkpoint {
                path: path.to_path_buf(),
                message,
            })?;
        }
        Ok(t)
    }

    /// Puts the environments back mid-episode as a checkpoint saw them.
    fn restore_rollout(&mut self, r: &RolloutState) -> std::result::Result<(), String> {
        let (next_obs, recent) = self.envs.restore_rollout(r)?;
        self.next_obs = next_obs;
        self.recent = recent;
        Ok(())
    }

    /// The rollout state a checkpoint carries ([`RolloutState`]): every environment's
    /// episode, a single ownship's or a multi-agent one's.
    fn rollout_state(&self) -> Option<RolloutState> {
        Some(self.envs.rollout_state(&self.next_obs, &self.recent))
    }

    fn assemble(
        setup: &TrainSetup,
        model: ActorCritic,
        optim: Adam,
        progress: Progress,
        fresh_episodes: bool,
    ) -> Self {
        let exp = setup.scenario.clone();
        let (cfg, lag) = setup.algorithm.ppo_schedule();
        let mut envs = Envs::new(
            &exp,
            &setup.baselines,
            cfg.num_envs,
            env_seed(progress.seed, progress.iteration),
        );
        let mappo = setup.algorithm.mappo().map(|m| m.critic_input);
        if mappo.is_some() {
            envs.track_global_state();
        }
        let plain = PlainActorCritic::from_module(&model);
        let mut t = PpoTrainer {
            next_obs: envs.obs().to_vec(),
            exp,
            cfg,
            lag,
            mappo,
            algorithm: setup.algorithm.kind.name(),
            total_timesteps: setup.total_timesteps,
            threads: setup.threads,
            networks: setup.networks.clone(),
            model,
            optim,
            plain,
            envs,
            p: progress,
            started: Instant::now(),
            recent: VecDeque::with_capacity(RECENT_EPISODES),
            timings: Timings::default(),
        };
        if fresh_episodes {
            let mut obs = std::mem::take(&mut t.next_obs);
            t.p.obs_norm.update_and_apply(&mut obs);
            t.next_obs = obs;
        }
        t
    }

    /// The critic's input for the normalised observations `obs` of rows `rows`: `obs`
    /// itself, or MAPPO's rows — each row's observation then the global state it sees (or
    /// that state alone); with `at_end` the state its flight ended in.
    fn critic_input<'a>(
        &self,
        obs: &'a [f32],
        rows: std::ops::Range<usize>,
        at_end: bool,
    ) -> std::borrow::Cow<'a, [f32]> {
        let Some(input) = self.mappo else {
            return std::borrow::Cow::Borrowed(obs);
        };
        let d = self.envs.observation_dim();
        let mut out = Vec::with_capacity(rows.len() * self.plain.critic_dim());
        for (j, r) in rows.enumerate() {
            input.push_row(
                &obs[j * d..(j + 1) * d],
                self.envs.global_state(r, at_end),
                &mut out,
            );
        }
        std::borrow::Cow::Owned(out)
    }

    /// The PPO schedule.
    pub fn config(&self) -> &PpoConfig {
        &self.cfg
    }

    /// The trained policy (plain forward pass + observation normaliser).
    pub fn ppo_policy(&self) -> crate::agents::ppo::PpoPolicy {
        crate::agents::ppo::PpoPolicy::new(self.plain.clone(), self.p.obs_norm.clone())
    }

    /// `num_steps` steps of every environment with the current policy (sampled actions),
    /// then GAE: the batch the update trains on, advantages and returns filled. With a cost
    /// critic (PPO-Lagrangian) also the cost values, returns and advantages, and the costs
    /// of the episodes that finished.
    fn rollout(&mut self) -> (Batch, Option<CostRollout>) {
        let cfg = &self.cfg;
        let (n, t_len) = (cfg.num_envs, cfg.num_steps);
        let (d, a) = (self.envs.observation_dim(), self.envs.action_dim());
        let total = n * t_len;

        // --- Rollout ------------------------------------------------------------------------
        let mut batch = Batch {
            obs_dim: d,
            act_dim: a,
            obs: Vec::with_capacity(total * d),
            actions: Vec::with_capacity(total * a),
            log_probs: Vec::with_capacity(total),
            advantages: Vec::new(),
            returns: Vec::new(),
            values: Vec::with_capacity(total),
            cost_returns: Vec::new(),
            cost_values: Vec::new(),
            critic_dim: if self.mappo.is_some() {
                self.plain.critic_dim()
            } else {
                0
            },
            critic_obs: Vec::new(),
        };
        let mut rewards = Vec::with_capacity(total);
        let mut terminated = Vec::with_capacity(total);
        let mut truncated = Vec::with_capacity(total);
        let mut final_values = vec![0.0f32; total];
        // Multi-agent rows whose aircraft was flying at each step (the rest are dropped).
        let mut mask: Vec<bool> = Vec::with_capacity(if self.envs.active().is_some() {
            total
        } else {
            0
        });
        let mut actions = vec![0.0f32; n * a];
        self.envs
            .set_training_progress(self.p.global_step as f64 / self.total_timesteps.max(1) as f64);
        let std: Vec<f32> = self.plain.log_std.iter().map(|l| l.exp()).collect();
        let (actor, critic) = (
            MlpParams::from_module(&self.model.actor),
            MlpParams::from_module(&self.model.critic),
        );
        // PPO-Lagrangian: the per-step cost (the conflict flag) and its critic.
        let cost_critic = self.model.cost_critic.as_ref().map(MlpParams::from_module);
        let mut costs = Vec::new();
        let mut final_cost_values = vec![0.0f32; if cost_critic.is_some() { total } else { 0 }];
        let mut episode_costs = Vec::new();
        let critic_act = self.networks.critic.activation;
        for step in 0..t_len {
            let t0 = Instant::now();
            batch.obs.extend_from_slice(&self.next_obs);
            // One batched policy and value pass over the environments.
            let means =
                flat::forward_rows(&actor, self.networks.actor.activation, &self.next_obs, n);
            {
                let cin = self.critic_input(&self.next_obs, 0..n, false);
                batch
                    .values
                    .extend(flat::forward_rows(&critic, critic_act, &cin, n));
                if let Some(cc) = &cost_critic {
                    batch
                        .cost_values
                        .extend(flat::forward_rows(cc, critic_act, &cin, n));
                }
                if self.mappo.is_some() {
                    batch.critic_obs.extend_from_slice(&cin);
                }
            }
            for i in 0..n {
                let mean = &means[i * a..(i + 1) * a];
                let act = &mut actions[i * a..(i + 1) * a];
                for k in 0..a {
                    let eps: f32 = StandardNormal.sample(&mut self.p.rng);
                    act[k] = mean[k] + std[k] * eps;
                }
                batch
                    .log_probs
                    .push(gaussian::log_prob(act, mean, &self.plain.log_std) as f32);
            }
            batch.actions.extend_from_slice(&actions);
            let acted: Option<Vec<bool>> = self.envs.active().map(<[bool]>::to_vec);
            let t1 = Instant::now();
            self.envs.step(&actions);
            let t2 = Instant::now();
            if let Some(c) = &mut self.p.conflict_steps {
                *c += self.envs.conflicts().iter().filter(|&&c| c).count() as u64;
            }
            self.timings.env += t2 - t1;

            let mut r = self.envs.rewards().to_vec();
            let (term, trunc) = (self.envs.terminated(), self.envs.truncated());
            match &acted {
                None => self.p.reward_scaler.scale(&mut r, |i| term[i] || trunc[i]),
                Some(m) => self
                    .p
                    .reward_scaler
                    .scale_rows(&mut r, |i| term[i] || trunc[i], m),
            }
            rewards.extend_from_slice(&r);
            terminated.extend_from_slice(term);
            truncated.extend_from_slice(trunc);
            if cost_critic.is_some() {
                costs.extend(
                    self.envs
                        .conflicts()
                        .iter()
                        .map(|&c| f32::from(u8::from(c))),
                );
            }
            if let Some(m) = acted {
                mask.extend(m);
            }
            // A truncated episode bootstraps from the value of its final observation.
            for i in 0..n {
                if self.envs.truncated()[i] && !self.envs.terminated()[i] {
                    let mut fo = self.envs.final_obs()[i * d..(i + 1) * d].to_vec();
                    self.p.obs_norm.apply(&mut fo);
                    let cin = self.critic_input(&fo, i..i + 1, true);
                    final_values[step * n + i] = self.plain.value(&cin);
                    if let Some(cc) = &cost_critic {
                        final_cost_values[step * n + i] =
                            flat::forward_rows(cc, critic_act, &cin, 1)[0];
                    }
                }
            }
            self.next_obs.copy_from_slice(self.envs.obs());
            let mut obs = std::mem::take(&mut self.next_obs);
            match self.envs.active() {
                None => self.p.obs_norm.update_and_apply(&mut obs),
                Some(live) => self.p.obs_norm.update_and_apply_rows(&mut obs, live),
            }
            self.next_obs = obs;
            for e in self.envs.drain_finished() {
                episode_costs.push(e.conflict_steps);
                log::remember(&mut self.recent, e);
            }
            self.timings.inference += (t1 - t0) + t2.elapsed();
        }
        // Decisions are the rows that flew: every row for the single ownship.
        let decided = if mask.is_empty() {
            total
        } else {
            mask.iter().filter(|&&m| m).count()
        };
        self.timings.decisions += decided as u64;
        self.p.global_step += decided as u64;
        let last_input = self.critic_input(&self.next_obs, 0..n, false);
        let last_values = flat::forward_rows(&critic, critic_act, &last_input, n);

        // --- Advantages ---------------------------------------------------------------------
        let (adv, ret) = gae(&GaeInput {
            num_envs: n,
            rewards: &rewards,
            values: &batch.values,
            terminated: &terminated,
            truncated: &truncated,
            final_values: &final_values,
            last_values: &last_values,
            gamma: cfg.gamma as f32,
            lambda: cfg.gae_lambda as f32,
        });
        batch.advantages = adv;
        batch.returns = ret;
        let cost = match (&cost_critic, &self.lag) {
            (Some(cc), Some(lag)) => {
                let last = flat::forward_rows(cc, critic_act, &last_input, n);
                let (advantages, returns) = gae(&GaeInput {
                    num_envs: n,
                    rewards: &costs,
                    values: &batch.cost_values,
                    terminated: &terminated,
                    truncated: &truncated,
                    final_values: &final_cost_values,
                    last_values: &last,
                    gamma: lag.cost_gamma as f32,
                    lambda: lag.cost_gae_lambda as f32,
                });
                batch.cost_returns = returns;
                Some(CostRollout {
                    advantages,
                    episode_costs,
                })
            }
            _ => None,
        };
        if !mask.is_empty() {
            let mut cost = cost;
            batch.keep_rows(&mask, cost.as_mut().map(|c| &mut c.advantages));
            return (batch, cost);
        }
        (batch, cost)
    }

    /// This iteration's learning rate: annealed linearly from `learning_rate` to 0 over the
    /// run when `anneal_lr`.
    fn learning_rate(&self) -> f64 {
        let cfg = &self.cfg;
        if cfg.anneal_lr {
            let frac = if self.envs.active().is_some() {
                // Multi-agent rollouts decide fewer steps than rows × steps (aircraft that
                // left): the schedule follows the decisions.
                1.0 - self.p.global_step as f64 / self.total_timesteps.max(1) as f64
            } else {
                1.0 - self.p.iteration as f64
                    / cfg.num_iterations(self.total_timesteps).max(1) as f64
            };
            cfg.learning_rate * frac.max(0.0)
        } else {
            cfg.learning_rate
        }
    }

    /// One iteration: rollout and GAE ([`PpoTrainer::rollout`]), the update, its log row.
    fn run_iteration(&mut self) -> Result<LogRow> {
        let it_start = Instant::now();
        let lr = self.learning_rate();
        let (mut batch, cost) = self.rollout();
        let total = batch.len();
        let explained_variance = explained_variance(&batch.values, &batch.returns);
        // PPO-Lagrangian: λ from this rollout's episode costs, then the combined advantage.
        let mut episode_cost = f64::NAN;
        if let (Some(c), Some(lag), Some(mult)) = (&cost, &self.lag, &mut self.p.multiplier) {
            if !c.episode_costs.is_empty() {
                episode_cost = c.episode_costs.iter().map(|&x| x as f64).sum::<f64>()
                    / c.episode_costs.len() as f64;
                mult.update(episode_cost, lag.cost_limit, lag.lambda_lr, lag.lambda_max);
            }
            lagrangian::combine_advantages(&mut batch.advantages, &c.advantages, mult.lambda);
        }
        let cfg = &self.cfg;

        // --- Update -------------------------------------------------------------------------
        let t_up = Instant::now();
        let model = self.model.clone();
        let updated = update::update(
            model,
            &mut self.optim,
            &batch,
            cfg,
            lr,
            &mut self.p.rng,
            self.threads,
            &mut self.timings.phases,
        );
        let (model, stats) = updated.map_err(|nf| {
            Error::Runtime(format!(
                "non-finite loss at iteration {} (epoch {}, minibatch {}): the update diverged, \
                     nothing of this iteration is kept (check ppo.learning_rate, \
                     ppo.max_grad_norm and the reward and observation scales)",
                self.p.iteration + 1,
                nf.epoch + 1,
                nf.minibatch + 1
            ))
        })?;
        self.model = model;
        self.plain = PlainActorCritic::from_module(&self.model);
        self.timings.update += t_up.elapsed();
        self.timings.samples_epochs += (total * stats.epochs) as u64;
        self.p.iteration += 1;

        let core = CoreMetrics::of(
            &self.recent,
            self.wall_time_s(),
            total as f64 / it_start.elapsed().as_secs_f64(),
            self.p.conflict_steps,
        );
        let own = PpoMetrics {
            policy_loss: stats.policy_loss,
            value_loss: stats.value_loss,
            entropy: stats.entropy,
            approx_kl: stats.approx_kl,
            clip_fraction: stats.clip_fraction,
            explained_variance,
            learning_rate: lr,
            grad_norm: stats.grad_norm,
            action_std: {
                let a = self.plain.log_std.len().max(1) as f64;
                self.plain
                    .log_std
                    .iter()
                    .map(|l| (*l as f64).exp())
                    .sum::<f64>()
                    / a
            },
        };
        let row = match &self.p.multiplier {
            None => LogRow::new(self.p.global_step, core, METRICS, own.values()),
            Some(mult) => {
                let extra = lagrangian::LagrangianMetrics {
                    episode_cost,
                    lagrange_multiplier: mult.lambda as f64,
                    cost_value_loss: stats.cost_value_loss,
                };
                let mut values = own.values();
                values.extend(extra.values());
                LogRow::new(self.p.global_step, core, lagrangian::metrics(), values)
            }
        };
        Ok(row)
    }

    fn write_checkpoint(&self, path: &Path) -> Result<()> {
        let state = TrainerState {
            format_version: FORMAT_VERSION,
            algorithm: self.algorithm.into(),
            critic_dim: self.mappo.map(|_| self.plain.critic_dim()),
            multiplier: self.p.multiplier.clone(),
            conflict_steps: self.p.conflict_steps,
            experiment: self.exp.name.clone(),
            obs_dim: self.exp.observation_dim(),
            act_dim: self.exp.action_dim(),
            hidden_units: 0,
            networks: Some(self.networks.clone()),
            seed: self.p.seed,
            iteration: self.p.iteration,
            global_step: self.p.global_step,
            wall_time_s: self.wall_time_s(),
            obs_norm: self.p.obs_norm.clone(),
            reward_scaler: self.p.reward_scaler.clone(),
            rng: self.p.rng.clone(),
            rollout: self.rollout_state(),
        };
        checkpoint::save(path, &state, &self.model, &self.optim)
    }
}

impl crate::agents::Trainer for PpoTrainer {
    fn iterate(&mut self) -> Result<LogRow> {
        self.run_iteration()
    }
    fn metrics(&self) -> &'static [Metric] {
        if self.lag.is_some() {
            lagrangian::metrics()
        } else {
            METRICS
        }
    }
    fn seed(&self) -> u64 {
        self.p.seed
    }
    fn iteration(&self) -> usize {
        self.p.iteration
    }
    fn global_step(&self) -> u64 {
        self.p.global_step
    }
    fn total_timesteps(&self) -> u64 {
        self.total_timesteps
    }
    fn wall_time_s(&self) -> f64 {
        self.p.wall_before + self.started.elapsed().as_secs_f64()
    }
    fn save(&self, path: &Path) -> Result<()> {
        self.write_checkpoint(path)
    }
    fn policy(&self) -> Box<dyn crate::agents::Policy + Send> {
        Box::new(self.ppo_policy())
    }
    fn profile(&self) -> Profile {
        let (t, p, c) = (&self.timings, &self.timings.phases, &self.cfg);
        Profile {
            schedule: format!(
                "{} envs, batch {}, minibatch {}, {} epochs",
                c.num_envs,
                c.batch_size(),
                c.minibatch_size(),
                c.update_epochs
            ),
            threads: self.threads,
            env: t.env,
            inference: t.inference,
            update: t.update,
            decisions: t.decisions,
            update_units: t.samples_epochs,
            update_unit: "sample per epoch",
            phases: vec![
                ("gather", p.gather),
                ("gradient", p.gradient),
                ("forward (thread time)", p.forward),
                ("backward (thread time)", p.backward),
                ("clip", p.clip),
                ("optimizer", p.optimizer),
            ],
            flops_per_unit: None,
            memory: None,
        }
    }
    fn reset_profile(&mut self) {
        self.timings = Timings::default();
    }
}

/// 1 − Var(returns − values) / Var(returns); NaN when the returns do not vary.
pub fn explained_variance(values: &[f32], returns: &[f32]) -> f64 {
    let var = |x: &mut dyn Iterator<Item = f64>| {
        let v: Vec<f64> = x.collect();
        let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
        v.iter().map(|a| (a - m).powi(2)).sum::<f64>() / v.len().max(1) as f64
    };
    let vr = var(&mut returns.iter().map(|&r| r as f64));
    if vr == 0.0 {
        return f64::NAN;
    }
    let vd = var(&mut returns.iter().zip(values).map(|(&r, &v)| (r - v) as f64));
    1.0 - vd / vr
}
