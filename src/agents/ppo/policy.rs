//! A trained PPO policy behind the common [`Policy`] interface: observation normaliser +
//! plain-Rust actor, mean or seeded sampled actions. No autodiff, no tensors: this is what
//! runs in evaluation and what would run onboard.

use std::path::Path;

use burn::prelude::Device;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

use crate::agents::Policy;
use crate::agents::ppo::checkpoint;
use crate::agents::ppo::network::PlainActorCritic;
use crate::agents::ppo::normalizer::ObsNormalizer;
use crate::error::Result;
use crate::sim::UasEnv;
use crate::sim::scenario::{ActionMode, Scenario};

/// A trained PPO policy: observation normaliser + plain-Rust actor.
#[derive(Debug, Clone)]
pub struct PpoPolicy {
    net: PlainActorCritic,
    obs_norm: ObsNormalizer,
    mode: ActionMode,
    rng: Pcg64Mcg,
    obs: Vec<f32>,
    mean: Vec<f32>,
    name: String,
}

impl PpoPolicy {
    /// The policy of `net` behind `obs_norm`, acting with the mean action until told otherwise.
    pub fn new(net: PlainActorCritic, obs_norm: ObsNormalizer) -> Self {
        let (d, a) = (net.obs_dim(), net.act_dim());
        PpoPolicy {
            net,
            obs_norm,
            mode: ActionMode::Mean,
            rng: Pcg64Mcg::seed_from_u64(0),
            obs: vec![0.0; d],
            mean: vec![0.0; a],
            name: "ppo".into(),
        }
    }

    /// Loads the policy of a checkpoint file, checked against `exp`.
    pub fn load(path: &Path, exp: &Scenario) -> Result<Self> {
        let ck = checkpoint::load(path, exp, &Device::flex())?;
        let mut p = PpoPolicy::new(ck.plain(), ck.state.obs_norm.clone());
        p.name = format!("ppo ({})", path.display());
        Ok(p)
    }

    /// Renames the policy (the name shown in summaries).
    pub fn set_name(&mut self, name: String) {
        self.name = name;
    }

    /// The Gaussian mean for a raw observation (normalised here).
    pub fn mean_action(&mut self, obs: &[f32], action: &mut [f32]) {
        self.obs.copy_from_slice(obs);
        self.obs_norm.apply(&mut self.obs);
        self.net.mean(&self.obs, action);
    }
}

impl Policy for PpoPolicy {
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
        let mut mean = std::mem::take(&mut self.mean);
        self.mean_action(obs, &mut mean);
        action.copy_from_slice(&mean);
        if self.mode == ActionMode::Sampled {
            for (a, ls) in action.iter_mut().zip(&self.net.log_std) {
                let eps: f32 = StandardNormal.sample(&mut self.rng);
                *a += ls.exp() * eps;
            }
        }
        self.mean = mean;
    }
}
