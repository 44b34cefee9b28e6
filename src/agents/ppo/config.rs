//! The PPO schedule: every hyper-parameter is one documented field of the experiment's
//! `[ppo]` table. `Default` holds OpenAI Baselines' ppo2 MuJoCo defaults (the paper trained
//! with Baselines and gives no other values, paper §3.5 and §4).

use serde::{Deserialize, Serialize};

/// PPO hyper-parameters (CleanRL `ppo_continuous_action.py` names).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Environment steps of the whole run (all environments together).
    pub total_timesteps: u64,
    /// Environments stepped together (one batched policy pass per step).
    pub num_envs: usize,
    /// Steps per environment per rollout; the batch is `num_envs × num_steps`.
    pub num_steps: usize,
    /// Minibatches per epoch; the minibatch is `batch / num_minibatches`.
    pub num_minibatches: usize,
    /// Passes over each batch.
    pub update_epochs: usize,
    /// Adam learning rate (annealed linearly to 0 when `anneal_lr`).
    pub learning_rate: f64,
    /// Anneal the learning rate linearly to 0 over the run.
    pub anneal_lr: bool,
    /// Adam ε.
    pub adam_eps: f64,
    /// Discount γ.
    pub gamma: f64,
    /// GAE λ.
    pub gae_lambda: f64,
    /// Normalise advantages per minibatch.
    pub norm_adv: bool,
    /// Surrogate clipping ε (paper: 0.2).
    pub clip_coef: f64,
    /// Clip the value update to `clip_coef` around the old value (Baselines does).
    pub clip_vloss: bool,
    /// Entropy bonus β (paper eq. 16).
    pub ent_coef: f64,
    /// Value-loss coefficient.
    pub vf_coef: f64,
    /// Global gradient-norm clip (over all parameters together).
    pub max_grad_norm: f64,
    /// Stop an update's epochs early when the approximate KL exceeds this (off when absent).
    pub target_kl: Option<f64>,
    /// Hidden units of each of the two tanh layers, actor and critic alike (paper: 64).
    pub hidden_units: usize,
    /// Initial log standard deviation of the Gaussian policy.
    pub log_std_init: f64,
    /// Running mean/variance observation normalisation (Baselines VecNormalize).
    pub normalize_obs: bool,
    /// Scale rewards by the running std of the discounted return (Baselines VecNormalize).
    pub normalize_reward: bool,
    /// Clip normalised observations to ±this.
    pub obs_clip: f64,
    /// Clip scaled rewards to ±this.
    pub reward_clip: f64,
    /// Write a checkpoint every this many iterations (and always at the end).
    pub checkpoint_every: usize,
    /// …and whenever this many seconds passed since the last one, so that a kill
    /// (SIGKILL, power loss) loses at most this much training plus one iteration.
    pub checkpoint_every_s: f64,
    /// Evaluate the policy on the validation protocol every this many environment steps
    /// (0: never). The run keeps the best validation policy as `best.ckpt`.
    pub eval_every: u64,
    /// Episodes of each validation evaluation.
    pub eval_episodes: usize,
    /// Threads of the update (absent: the machine's cores). The result does not depend on
    /// it: every minibatch is split into the same row chunks whatever the thread count.
    /// `compare --jobs` trainings side by side want 1 each.
    pub threads: Option<usize>,
}

impl Default for PpoConfig {
    /// Baselines ppo2 `mujoco()` defaults: 1 M steps, 1 env, nsteps 2048, 32 minibatches,
    /// 10 epochs, lr 3e-4 annealed, Adam ε 1e-5, γ 0.99, λ 0.95, clip 0.2 (value clipped
    /// too), ent 0, vf 0.5, max grad norm 0.5, 2×64 tanh, log-std 0, VecNormalize on with
    /// clip 10; checkpoints every 10 iterations or 20 s, whichever comes first; the update on every core; a 100-episode
    /// validation every 100,000 steps (not Baselines': the workbench's model selection).
    fn default() -> Self {
        PpoConfig {
            total_timesteps: 1_000_000,
            num_envs: 1,
            num_steps: 2048,
            num_minibatches: 32,
            update_epochs: 10,
            learning_rate: 3e-4,
            anneal_lr: true,
            adam_eps: 1e-5,
            gamma: 0.99,
            gae_lambda: 0.95,
            norm_adv: true,
            clip_coef: 0.2,
            clip_vloss: true,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: None,
            hidden_units: 64,
            log_std_init: 0.0,
            normalize_obs: true,
            normalize_reward: true,
            obs_clip: 10.0,
            reward_clip: 10.0,
            checkpoint_every: 10,
            checkpoint_every_s: 20.0,
            eval_every: 100_000,
            eval_episodes: 100,
            threads: None,
        }
    }
}

impl PpoConfig {
    /// Samples per rollout.
    pub fn batch_size(&self) -> usize {
        self.num_envs * self.num_steps
    }
    /// Samples per minibatch.
    pub fn minibatch_size(&self) -> usize {
        self.batch_size() / self.num_minibatches.max(1)
    }
    /// Threads the update runs on: `threads`, or the machine's cores.
    pub fn update_threads(&self) -> usize {
        self.threads.unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        })
    }

    /// Iterations needed for `total_timesteps` (rounded up).
    pub fn num_iterations(&self) -> usize {
        (self.total_timesteps as usize).div_ceil(self.batch_size().max(1))
    }

    /// Range checks, reported against `origin` and `ppo.<field>`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let bad = |f: &str, m: &str| Err((format!("ppo.{f}"), m.to_string()));
        if self.total_timesteps == 0 {
            return bad("total_timesteps", "must be >= 1");
        }
        if self.num_envs == 0 {
            return bad("num_envs", "must be >= 1");
        }
        if self.num_steps == 0 {
            return bad("num_steps", "must be >= 1");
        }
        if self.total_timesteps > 1_000_000_000_000 {
            return bad("total_timesteps", "must be <= 10^12");
        }
        if self.num_envs > 4096 {
            return bad("num_envs", "must be within 1..=4096");
        }
        if self.num_steps > 1 << 20 {
            return bad("num_steps", "must be within 1..=1048576");
        }
        if self.num_minibatches == 0 || !self.batch_size().is_multiple_of(self.num_minibatches) {
            return Err((
                "ppo.num_minibatches".into(),
                format!(
                    "{} does not divide the batch of {} (num_envs × num_steps)",
                    self.num_minibatches,
                    self.batch_size()
                ),
            ));
        }
        if self.minibatch_size() < 2 {
            return bad(
                "num_minibatches",
                "leaves minibatches of 1 sample (advantage normalisation needs 2 or more)",
            );
        }
        if !(1..=1000).contains(&self.update_epochs) {
            return bad("update_epochs", "must be within 1..=1000");
        }
        if !(1..=4096).contains(&self.hidden_units) {
            return bad("hidden_units", "must be within 1..=4096");
        }
        if self.checkpoint_every == 0 {
            return bad("checkpoint_every", "must be >= 1");
        }
        if !(self.checkpoint_every_s.is_finite() && self.checkpoint_every_s >= 0.1) {
            return bad("checkpoint_every_s", "must be a number of seconds >= 0.1");
        }
        if self.eval_every > 0 && !(1..=100_000).contains(&self.eval_episodes) {
            return bad("eval_episodes", "must be within 1..=100000");
        }
        if let Some(t) = self.threads
            && !(1..=1024).contains(&t)
        {
            return bad("threads", "must be within 1..=1024");
        }
        for (f, v, lo, hi) in [
            ("learning_rate", self.learning_rate, 0.0, f64::INFINITY),
            ("adam_eps", self.adam_eps, 0.0, f64::INFINITY),
            ("clip_coef", self.clip_coef, 0.0, f64::INFINITY),
            ("max_grad_norm", self.max_grad_norm, 0.0, f64::INFINITY),
            ("obs_clip", self.obs_clip, 0.0, f64::INFINITY),
            ("reward_clip", self.reward_clip, 0.0, f64::INFINITY),
        ] {
            if !(v.is_finite() && v > lo && v < hi && f32_normal(v)) {
                return bad(
                    f,
                    "must be a number > 0 that f32 represents (1.2e-38..3.4e38)",
                );
            }
        }
        for (f, v) in [("gamma", self.gamma), ("gae_lambda", self.gae_lambda)] {
            if !(0.0..=1.0).contains(&v) {
                return bad(f, "must be within [0, 1]");
            }
        }
        for (f, v) in [("ent_coef", self.ent_coef), ("vf_coef", self.vf_coef)] {
            if !(v.is_finite() && v >= 0.0 && (v == 0.0 || f32_normal(v))) {
                return bad(f, "must be 0 or a number > 0 that f32 represents");
            }
        }
        if !(-20.0..=5.0).contains(&self.log_std_init) {
            return bad("log_std_init", "must be within [-20, 5]");
        }
        if let Some(kl) = self.target_kl
            && !(kl.is_finite() && kl > 0.0 && f32_normal(kl))
        {
            return bad("target_kl", "must be a finite number > 0");
        }
        Ok(())
    }
}

/// Whether `v` stays a normal, finite number in f32 (the networks' precision).
fn f32_normal(v: f64) -> bool {
    (v as f32).is_normal()
}
