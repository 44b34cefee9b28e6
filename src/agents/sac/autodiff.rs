//! SAC's two gradients (`update.rs`, steps 4 and 5) in burn's tensor ops, differentiated by
//! burn's autodiff: the reference the fast path is tested against, and `sac.gradient =
//! "autodiff"`. The same losses on the same draws; the weights go into a burn module
//! ([`SacModel`]) per call and the gradients come back as flat buffers.

use burn::optim::GradientsParams;
use burn::prelude::*;

use crate::agents::network::Networks;
use crate::agents::nn::flat::MlpParams;
use crate::agents::nn::module::Mlp;
use crate::agents::ppo::gaussian::LN_SQRT_2PI;
use crate::agents::sac::networks::{SacModel, SacParams};
use crate::agents::sac::update::{Batch, Gradients, Noise, SQUASH_EPS, StepSettings};

/// Burn's autodiff on the flex CPU backend.
pub struct Autodiff {
    shapes: Networks,
    device: Device,
}

impl Autodiff {
    /// The reference for networks of `shapes`.
    pub fn new(shapes: &Networks) -> Self {
        Autodiff {
            shapes: shapes.clone(),
            device: Device::flex().autodiff(),
        }
    }

    fn matrix(&self, v: &[f32], rows: usize, cols: usize) -> Tensor<2> {
        Tensor::<2>::from_data(TensorData::new(v.to_vec(), [rows, cols]), &self.device)
    }
}

/// `(tanh u, log π)` of the squashed Gaussian on `obs` with draws `eps` (`update.rs`).
fn sample(actor: &Mlp, obs: Tensor<2>, eps: Tensor<2>, s: &StepSettings) -> (Tensor<2>, Tensor<2>) {
    let [m, a] = eps.dims();
    let out = actor.forward(obs);
    let mu = out.clone().narrow(1, 0, a);
    let log_std = out.narrow(1, a, a).clamp(s.log_std_min, s.log_std_max);
    let u = mu + log_std.clone().exp() * eps.clone();
    let t = crate::agents::nn::module::tanh(u);
    let gauss = (eps.square().mul_scalar(-0.5) - log_std).sub_scalar(LN_SQRT_2PI as f32);
    let squash = (t.clone().square().neg().add_scalar(1.0 + SQUASH_EPS)).log();
    let log_prob = (gauss - squash).sum_dim(1).reshape([m, 1]);
    (t, log_prob)
}

fn scalar(t: Tensor<1>) -> f64 {
    t.into_scalar::<f32>() as f64
}

impl Gradients for Autodiff {
    fn critic(
        &mut self,
        p: &SacParams,
        b: &Batch,
        noise: &Noise,
        alpha: f32,
        s: &StepSettings,
    ) -> ([MlpParams; 2], f64, f64, f64) {
        let (m, d, a) = (b.len(), b.obs_dim, b.act_dim);
        let model = SacModel::from_params(p, &self.shapes, &self.device);
        let obs = self.matrix(&b.obs, m, d);
        let next = self.matrix(&b.next_obs, m, d);
        let (_, logp) = sample(&model.actor, obs.clone(), self.matrix(&noise.eps, m, a), s);
        let logp_mean = scalar(logp.mean());
        // The soft target, without gradient.
        let (a_next, logp_next) = sample(
            &model.actor,
            next.clone(),
            self.matrix(&noise.eps_next, m, a),
            s,
        );
        let sa_next = Tensor::cat(vec![next, a_next], 1);
        let q_next = model
            .q1_target
            .forward(sa_next.clone())
            .min_pair(model.q2_target.forward(sa_next))
            - logp_next.mul_scalar(alpha);
        let not_done = self.matrix(&b.terminated, m, 1).neg().add_scalar(1.0);
        let y = (self.matrix(&b.rewards, m, 1) + not_done * q_next.mul_scalar(s.gamma)).detach();
        let sa = Tensor::cat(vec![obs, self.matrix(&b.actions, m, a)], 1);
        let q1 = model.q1.forward(sa.clone());
        let q2 = model.q2.forward(sa);
        let q_mean = scalar(q1.clone().mean());
        let loss = ((q1 - y.clone()).square().mean() + (q2 - y).square().mean()).mul_scalar(0.5);
        let qf_loss = scalar(loss.clone());
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        (
            [
                MlpParams::gradients_of(&grads, &model.q1),
                MlpParams::gradients_of(&grads, &model.q2),
            ],
            qf_loss,
            q_mean,
            logp_mean,
        )
    }

    fn actor(
        &mut self,
        p: &SacParams,
        b: &Batch,
        noise: &Noise,
        alpha: f32,
        s: &StepSettings,
    ) -> (MlpParams, f64) {
        let (m, d, a) = (b.len(), b.obs_dim, b.act_dim);
        let model = SacModel::from_params(p, &self.shapes, &self.device);
        let obs = self.matrix(&b.obs, m, d);
        let (a_pi, logp) = sample(&model.actor, obs.clone(), self.matrix(&noise.eps, m, a), s);
        let sa = Tensor::cat(vec![obs, a_pi], 1);
        let min_q = model.q1.forward(sa.clone()).min_pair(model.q2.forward(sa));
        let loss = (logp.mul_scalar(alpha) - min_q).mean();
        let actor_loss = scalar(loss.clone());
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        (MlpParams::gradients_of(&grads, &model.actor), actor_loss)
    }
}
