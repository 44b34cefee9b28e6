//! A trained SAC policy behind the common [`Policy`] interface: the plain-Rust actor, the
//! deterministic action `tanh μ(s)` (SB3's `predict(deterministic=True)`) or a seeded sample
//! `tanh(μ + σ·ε)`. No autodiff, no tensors, no observation normaliser (SAC trains on the
//! raw observations, as SB3 does by default).

use std::path::Path;

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

use crate::agents::Policy;
use crate::agents::network::Activation;
use crate::agents::nn::flat::MlpParams;
use crate::agents::nn::plain::PlainMlp;
use crate::error::Result;
use crate::sim::UasEnv;
use crate::sim::scenario::{ActionMode, Scenario};

/// A trained SAC actor.
#[derive(Debug, Clone)]
pub struct SacPolicy {
    actor: PlainMlp,
    log_std_min: f32,
    log_std_max: f32,
    mode: ActionMode,
    rng: Pcg64Mcg,
    scratch: Vec<f32>,
    out: Vec<f32>,
    name: String,
}

impl SacPolicy {
    /// The policy of actor weights `actor` (outputs μ then raw log σ) with its activation
    /// and the log-std clamp.
    pub fn new(
        actor: &MlpParams,
        activation: Activation,
        log_std_min: f32,
        log_std_max: f32,
    ) -> Self {
        let actor = PlainMlp::from_params(actor, activation);
        SacPolicy {
            scratch: vec![0.0; 2 * actor.widest()],
            out: vec![0.0; actor.d_out()],
            actor,
            log_std_min,
            log_std_max,
            mode: ActionMode::Mean,
            rng: Pcg64Mcg::seed_from_u64(0),
            name: "sac".into(),
        }
    }

    /// Loads the policy of a checkpoint file, checked against `exp`.
    pub fn load(path: &Path, exp: &Scenario) -> Result<Self> {
        let ck = crate::agents::sac::checkpoint::load(path, exp)?;
        let mut p = ck.policy();
        p.name = format!("sac ({})", path.display());
        Ok(p)
    }

    /// The actor's plain forward pass (for export).
    pub fn actor(&self) -> &PlainMlp {
        &self.actor
    }

    /// The deterministic action `tanh μ(obs)`.
    pub fn mean_action(&mut self, obs: &[f32], action: &mut [f32]) {
        self.actor.forward(obs, &mut self.scratch, &mut self.out);
        for (a, mu) in action.iter_mut().zip(&self.out) {
            *a = mu.tanh();
        }
    }
}

impl Policy for SacPolicy {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn fork(&self) -> Option<Box<dyn Policy + Send>> {
        Some(Box::new(self.clone()))
    }

    fn observe_act(&mut self, obs: &[f32], action: &mut [f32]) -> bool {
        self.mean_action(obs, action);
        true
    }

    fn begin_episode(&mut self, seed: u64, mode: ActionMode) {
        self.mode = mode;
        // Sampled evaluation actions come from their own stream, seeded per episode.
        self.rng = Pcg64Mcg::seed_from_u64(seed ^ 0x5EED_AC71_0000_0000);
    }

    fn act(&mut self, _env: &UasEnv, obs: &[f32], action: &mut [f32]) {
        if self.mode == ActionMode::Mean {
            self.mean_action(obs, action);
            return;
        }
        self.actor.forward(obs, &mut self.scratch, &mut self.out);
        let a = action.len();
        for (k, act) in action.iter_mut().enumerate() {
            let eps: f32 = StandardNormal.sample(&mut self.rng);
            let (u, _) = crate::agents::sac::update::pre_squash(
                self.out[k],
                self.out[a + k],
                eps,
                self.log_std_min,
                self.log_std_max,
            );
            *act = u.tanh();
        }
    }
}
