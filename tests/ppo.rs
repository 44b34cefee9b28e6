//! PPO pieces against closed forms and hand-computed values; checkpoints; resume; determinism.

mod common;

use burn::optim::GradientsParams;
use burn::prelude::*;
use workbench::agents::Trainer as _;
use workbench::agents::nn::plain::fast_tanh;
use workbench::agents::nn::team::with_team;
use workbench::agents::ppo::fused::MinibatchData;
use workbench::agents::ppo::gae::{GaeInput, gae};
use workbench::agents::ppo::gaussian::{self, LN_SQRT_2PI};
use workbench::agents::ppo::network::{ActorCritic, PlainActorCritic};
use workbench::agents::ppo::update::{Minibatch, clip_global_norm, losses};
use workbench::agents::ppo::{PpoConfig, PpoTrainer as Trainer};

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn gae_bootstraps_truncation_but_not_termination() {
    // One env, 4 steps: terminated after step 1, truncated after step 2 (final value 10),
    // rollout cut after step 3 (last value 7). γ = 0.9, λ = 0.8.
    let (adv, ret) = gae(&GaeInput {
        num_envs: 1,
        rewards: &[1.0, 2.0, 3.0, 4.0],
        values: &[0.5, 0.4, 0.3, 0.2],
        terminated: &[false, true, false, false],
        truncated: &[false, false, true, false],
        final_values: &[0.0, 99.0, 10.0, 0.0],
        last_values: &[7.0],
        gamma: 0.9,
        lambda: 0.8,
    });
    // δ3 = 4 + 0.9·7 − 0.2 = 10.1;  δ2 = 3 + 0.9·10 − 0.3 = 11.7 (chain cut);
    // δ1 = 2 − 0.4 = 1.6 (no bootstrap);  A0 = (1 + 0.9·0.4 − 0.5) + 0.72·1.6 = 2.012.
    let want = [2.012, 1.6, 11.7, 10.1];
    for (a, w) in adv.iter().zip(want) {
        assert!(close(*a as f64, w, 1e-5), "{adv:?}");
    }
    let want_ret = [2.512, 2.0, 12.0, 10.3];
    for (r, w) in ret.iter().zip(want_ret) {
        assert!(close(*r as f64, w, 1e-5), "{ret:?}");
    }
    // Two envs interleaved [step][env]: env 1 never ends, so A = δ + γλ·A_next throughout.
    let (adv, _) = gae(&GaeInput {
        num_envs: 2,
        rewards: &[1.0, 0.0, 1.0, 0.0],
        values: &[0.0, 1.0, 0.0, 1.0],
        terminated: &[true, false, true, false],
        truncated: &[false; 4],
        final_values: &[0.0; 4],
        last_values: &[0.0, 2.0],
        gamma: 0.5,
        lambda: 1.0,
    });
    // env 0: A = [1, 1]; env 1: δ1 = 0 + 0.5·2 − 1 = 0, δ0 = 0 + 0.5·1 − 1 = −0.5, A0 = −0.5.
    assert_eq!(adv, vec![1.0, -0.5, 1.0, 0.0]);
}

#[test]
fn gaussian_log_prob_and_entropy_match_closed_forms() {
    let ls = [0.5f32.ln(), 0.2f32];
    let mean = [-0.2f32, 1.0];
    let a = [0.3f32, 0.0];
    // N(0.3; −0.2, 0.5²) and N(0; 1, e^0.4).
    let s2 = (0.2f64).exp();
    let want = (-0.5 - 0.5f64.ln() - LN_SQRT_2PI) + (-0.5 * (1.0 / s2).powi(2) - 0.2 - LN_SQRT_2PI);
    assert!(close(gaussian::log_prob(&a, &mean, &ls), want, 1e-6));
    let h = |s: f64| 0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E * s * s).ln();
    assert!(close(gaussian::entropy(&ls), h(0.5) + h(s2), 1e-6));
}

#[test]
fn fast_tanh_matches_tanh() {
    for k in -2000..=2000 {
        let x = k as f32 / 100.0;
        assert!(
            (fast_tanh(x) - x.tanh()).abs() < 5e-7,
            "{x}: {} vs {}",
            fast_tanh(x),
            x.tanh()
        );
    }
}

fn tiny_model(obs: usize, act: usize, device: &Device) -> ActorCritic {
    ActorCritic::new(obs, act, &ActorCritic::two_tanh(16), -0.5, 3, device)
}

#[test]
fn orthogonal_init_has_orthonormal_vectors_times_the_gain() {
    let mut rng = <rand_pcg::Pcg64Mcg as rand::SeedableRng>::seed_from_u64(1);
    for (d_in, d_out, gain) in [
        (26usize, 64usize, 2f64.sqrt()),
        (64, 64, 2f64.sqrt()),
        (64, 1, 0.01),
        (64, 2, 1.0),
    ] {
        let w = workbench::agents::nn::module::orthogonal(d_in, d_out, gain, &mut rng);
        // Gram matrix over the shorter dimension is gain² · I.
        let (short, long) = (d_in.min(d_out), d_in.max(d_out));
        let at = |s: usize, l: usize| if d_out >= d_in { w[s * d_out + l] } else { w[l * d_out + s] } as f64;
        for a in 0..short {
            for b in 0..short {
                let dot: f64 = (0..long).map(|l| at(a, l) * at(b, l)).sum();
                let want = if a == b { gain * gain } else { 0.0 };
                assert!((dot - want).abs() < 1e-5, "{d_in}×{d_out}: ({a},{b}) {dot}");
            }
        }
    }
    // Same seed, same weights; another seed, other weights.
    let w1 = workbench::agents::nn::module::orthogonal(
        8,
        8,
        1.0,
        &mut <rand_pcg::Pcg64Mcg as rand::SeedableRng>::seed_from_u64(5),
    );
    let w2 = workbench::agents::nn::module::orthogonal(
        8,
        8,
        1.0,
        &mut <rand_pcg::Pcg64Mcg as rand::SeedableRng>::seed_from_u64(5),
    );
    let w3 = workbench::agents::nn::module::orthogonal(
        8,
        8,
        1.0,
        &mut <rand_pcg::Pcg64Mcg as rand::SeedableRng>::seed_from_u64(6),
    );
    assert_eq!(w1, w2);
    assert_ne!(w1, w3);
}

#[test]
fn burn_and_plain_forward_agree() {
    let device = Device::flex();
    let m = tiny_model(5, 2, &device);
    let mut plain = PlainActorCritic::from_module(&m);
    let x: Vec<f32> = (0..15).map(|k| (k as f32 * 0.37).sin()).collect();
    let mean = m.actor.forward(Tensor::<2>::from_data(
        TensorData::new(x.clone(), [3, 5]),
        &device,
    ));
    let mean: Vec<f32> = mean.into_data().try_into_vec().unwrap();
    let value = m.critic.forward(Tensor::<2>::from_data(
        TensorData::new(x.clone(), [3, 5]),
        &device,
    ));
    let value: Vec<f32> = value.into_data().try_into_vec().unwrap();
    for r in 0..3 {
        let mut out = [0.0f32; 2];
        plain.mean(&x[r * 5..(r + 1) * 5], &mut out);
        assert!((out[0] - mean[2 * r]).abs() < 1e-6 && (out[1] - mean[2 * r + 1]).abs() < 1e-6);
        assert!((plain.value(&x[r * 5..(r + 1) * 5]) - value[r]).abs() < 1e-5);
    }
    assert_eq!(plain.log_std, vec![-0.5, -0.5]);
}

#[test]
fn clipped_objective_on_crafted_ratios() {
    let device = Device::flex().autodiff();
    let m = tiny_model(3, 1, &device);
    let mut plain = PlainActorCritic::from_module(&m);
    let ratios = [0.5f64, 1.0, 1.5, 1.5, 0.5];
    let advs = [1.0f32, 1.0, 1.0, -1.0, -1.0];
    let obs: Vec<f32> = (0..15).map(|k| (k as f32 * 0.7).cos()).collect();
    let actions: Vec<f32> = (0..5).map(|k| 0.1 * k as f32 - 0.2).collect();
    let mut old = Vec::new();
    for i in 0..5 {
        let mut mean = [0.0f32];
        plain.mean(&obs[i * 3..(i + 1) * 3], &mut mean);
        let lp = gaussian::log_prob(&actions[i..i + 1], &mean, &plain.log_std);
        old.push((lp - ratios[i].ln()) as f32);
    }
    let t1 = |v: Vec<f32>| Tensor::<1>::from_data(TensorData::new(v, [5]), &device);
    let mb = Minibatch {
        obs: Tensor::<2>::from_data(TensorData::new(obs, [5, 3]), &device),
        critic_obs: None,
        actions: Tensor::<2>::from_data(TensorData::new(actions, [5, 1]), &device),
        old_log_probs: t1(old),
        advantages: t1(advs.to_vec()),
        returns: t1(vec![0.0; 5]),
        old_values: t1(vec![0.0; 5]),
        cost: None,
    };
    let cfg = PpoConfig {
        norm_adv: false,
        ent_coef: 0.0,
        ..PpoConfig::default()
    };
    let l = losses(&m, &mb, &cfg);
    // max(−A·r, −A·clip(r, 0.8, 1.2)): −0.5, −1, −1.2, 1.5, 0.8 → mean −0.08.
    let pg = l.policy.into_scalar::<f32>() as f64;
    assert!(close(pg, -0.08, 1e-4), "{pg}");
    let cf = l.clip_fraction.into_scalar::<f32>() as f64;
    assert!(close(cf, 0.8, 1e-6), "{cf}");
    // k3 KL: mean((r − 1) − ln r).
    let kl: f64 = ratios.iter().map(|r| (r - 1.0) - r.ln()).sum::<f64>() / 5.0;
    assert!(close(l.approx_kl.into_scalar::<f32>() as f64, kl, 1e-4));
    // Entropy of N(σ = e^−0.5).
    assert!(close(
        l.entropy.into_scalar::<f32>() as f64,
        -0.5 + 0.5 + LN_SQRT_2PI,
        1e-5
    ));
}

#[test]
fn global_norm_clipping_scales_all_gradients_together() {
    use workbench::agents::nn::flat::MlpParams;
    use workbench::agents::ppo::fused::LossGrads;
    // Every gradient entry is 1: the global norm is √(#params).
    let ones = |dims: [usize; 4]| {
        let mut p = MlpParams::zeros(&dims);
        p.values_mut().for_each(|g| *g = 1.0);
        p
    };
    let grads = |log_std: Vec<f32>, fill: bool| LossGrads {
        policy_loss: 0.0,
        value_loss: 0.0,
        entropy: 0.0,
        total: 0.0,
        approx_kl: 0.0,
        clip_fraction: 0.0,
        actor: if fill {
            ones([4, 64, 64, 2])
        } else {
            MlpParams::zeros(&[4, 64, 64, 2])
        },
        critic: if fill {
            ones([4, 64, 64, 1])
        } else {
            MlpParams::zeros(&[4, 64, 64, 1])
        },
        log_std,
        cost_value_loss: 0.0,
        cost_critic: None,
        forward: std::time::Duration::ZERO,
        backward: std::time::Duration::ZERO,
    };
    let mut g = grads(vec![1.0, 1.0], true);
    let n = (g.actor.values().count() + g.critic.values().count() + 2) as f64;
    let norm = clip_global_norm(&mut g, 0.5);
    assert!(close(norm, n.sqrt(), 1e-3), "{norm} vs {}", n.sqrt());
    // Every entry is now 0.5/√n: the clipped global norm is 0.5.
    assert!(
        g.actor.w[1]
            .iter()
            .all(|x| close(*x as f64, 0.5 / n.sqrt(), 1e-6))
    );
    assert!(
        g.critic.b[0]
            .iter()
            .all(|x| close(*x as f64, 0.5 / n.sqrt(), 1e-6))
    );
    assert!(
        g.log_std
            .iter()
            .all(|x| close(*x as f64, 0.5 / n.sqrt(), 1e-6))
    );
    assert!(close(g.norm(), 0.5, 1e-4));
    // Below the limit nothing changes.
    let mut g = grads(vec![0.1, 0.1], false);
    let norm = clip_global_norm(&mut g, 0.5);
    assert!(close(norm, 0.1 * 2f64.sqrt(), 1e-6));
    assert!(g.log_std.iter().all(|x| close(*x as f64, 0.1, 1e-7)));
}

/// A random minibatch for `model`: ratios spread around 1 (some clipped), values off their
/// returns, some value updates beyond the clip. Every row keeps a margin from the
/// objective's kinks — a ratio at 1 ± ε, a value change at ±ε, equal clipped and unclipped
/// value errors — where two correct implementations rounding differently take different
/// branches and so different gradients (one such row moved the critic's gradient by 1 %).
/// (observations, actions, old log-probabilities, advantages, returns, old values).
type Rows = (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>);

/// The hand-derived loss's view of `rows` (observations, actions, old log-probabilities,
/// `advantages` — normalised or not, as the caller chose — returns, old values), clip 0.2,
/// value coefficient 0.5.
fn minibatch<'a>(
    rows: &'a Rows,
    advantages: &'a [f32],
    (obs_dim, act_dim): (usize, usize),
    clip_vloss: bool,
    ent_coef: f32,
) -> MinibatchData<'a> {
    let (obs, actions, old_lp, _, ret, old_v) = rows;
    MinibatchData {
        obs_dim,
        act_dim,
        obs,
        critic_obs: None,
        actions,
        old_log_probs: old_lp,
        advantages,
        returns: ret,
        old_values: old_v,
        clip_coef: 0.2,
        clip_vloss,
        ent_coef,
        vf_coef: 0.5,
        cost: None,
    }
}

fn random_minibatch(model: &ActorCritic, m: usize, seed: u64) -> Rows {
    random_minibatch_with_critic_input(model, m, seed).0
}

/// [`random_minibatch`] and, where the critic reads more than the observation (MAPPO), its
/// input rows: each row's observation then random values (empty otherwise).
fn random_minibatch_with_critic_input(
    model: &ActorCritic,
    m: usize,
    seed: u64,
) -> (Rows, Vec<f32>) {
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, StandardNormal};
    const EPS: f32 = 0.2;
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
    let mut plain = PlainActorCritic::from_module(model);
    let (d, a) = (plain.obs_dim(), plain.act_dim());
    let obs: Vec<f32> = (0..m * d)
        .map(|_| StandardNormal.sample(&mut rng))
        .collect();
    let dc = plain.critic_dim();
    let critic_obs: Vec<f32> = if dc == d {
        Vec::new()
    } else {
        (0..m)
            .flat_map(|i| {
                let mut row = obs[i * d..(i + 1) * d].to_vec();
                row.extend((d..dc).map(|k| ((i * 31 + k * 7) as f32 * 0.37).sin()));
                row
            })
            .collect()
    };
    let mut actions = vec![0.0f32; m * a];
    let mut old_lp = Vec::new();
    let mut old_v = Vec::new();
    let mut ret = Vec::new();
    let mut mean = vec![0.0f32; a];
    for i in 0..m {
        plain.mean(&obs[i * d..(i + 1) * d], &mut mean);
        for k in 0..a {
            let noise: f32 = StandardNormal.sample(&mut rng);
            actions[i * a + k] = mean[k] + plain.log_std[k].exp() * noise;
        }
        let lp = gaussian::log_prob(&actions[i * a..(i + 1) * a], &mean, &plain.log_std);
        // The ratio is exp(-u).
        let u = loop {
            let u: f32 = rng.random_range(-0.4..0.4);
            let r = (-u).exp();
            if (r - (1.0 + EPS)).abs() > 0.01 && (r - (1.0 - EPS)).abs() > 0.01 {
                break u;
            }
        };
        old_lp.push(lp as f32 + u);
        let v = if critic_obs.is_empty() {
            plain.value(&obs[i * d..(i + 1) * d])
        } else {
            plain.value(&critic_obs[i * dc..(i + 1) * dc])
        };
        let dv = loop {
            let dv: f32 = rng.random_range(-0.5..0.5);
            if (dv.abs() - EPS).abs() > 0.01 {
                break dv;
            }
        };
        let ov = v + dv;
        old_v.push(ov);
        let clipped = ov + (v - ov).clamp(-EPS, EPS);
        ret.push(loop {
            let r: f32 = StandardNormal.sample(&mut rng);
            if dv.abs() < EPS || ((v - r).powi(2) - (clipped - r).powi(2)).abs() > 1e-2 {
                break r;
            }
        });
    }
    let adv: Vec<f32> = (0..m)
        .map(|_| {
            let x: f32 = StandardNormal.sample(&mut rng);
            2.0 * x + 0.3
        })
        .collect();
    ((obs, actions, old_lp, adv, ret, old_v), critic_obs)
}

#[test]
fn hand_derived_gradient_matches_burn_autodiff() {
    use workbench::agents::nn::flat::MlpParams;
    use workbench::agents::ppo::fused;
    use workbench::agents::ppo::update::normalize_advantages;
    // The fourth case has PPO-Lagrangian's cost critic, trained by the same value loss; the
    // last MAPPO's centralised critic, reading the observation and 23 more values.
    for (obs_dim, act_dim, clip_vloss, norm_adv, seed, with_cost, critic_extra) in [
        (26, 1, true, true, 1u64, false, 0),
        (26, 2, true, true, 2, false, 0),
        (11, 2, false, false, 3, false, 0),
        (26, 1, true, true, 4, true, 0),
        (15, 1, true, true, 5, false, 23),
    ] {
        let device = Device::flex().autodiff();
        let model = ActorCritic::with_critic_input(
            obs_dim,
            obs_dim + critic_extra,
            act_dim,
            &ActorCritic::two_tanh(64),
            -0.3,
            seed,
            with_cost,
            &device,
        );
        let m = 200;
        let (rows, critic_obs) = random_minibatch_with_critic_input(&model, m, seed + 10);
        assert_eq!(critic_obs.is_empty(), critic_extra == 0);
        let (obs, actions, old_lp, adv, ret, old_v) = rows.clone();
        // Cost targets away from the clipped value loss's branch points: every old value 0.5
        // from the value (the clamp saturates), each return off the two branches' tie.
        let cost_params = model.cost_critic.as_ref().map(MlpParams::from_module);
        let (cost_ret, cost_old_v): (Vec<f32>, Vec<f32>) = match &cost_params {
            Some(cc) => {
                let v = workbench::agents::nn::flat::forward_rows(
                    cc,
                    workbench::agents::network::Activation::Tanh,
                    &obs,
                    m,
                );
                v.iter()
                    .enumerate()
                    .map(|(i, &v)| {
                        let dv: f32 = if i % 2 == 0 { 0.5 } else { -0.5 };
                        let ov = v + dv;
                        let clipped = ov + (v - ov).clamp(-0.2, 0.2);
                        let mut r = (i % 5) as f32 * 0.3;
                        while dv.abs() > 0.2
                            && ((v - r).powi(2) - (clipped - r).powi(2)).abs() < 1e-2
                        {
                            r += 0.07;
                        }
                        (r, ov)
                    })
                    .unzip()
            }
            None => (Vec::new(), Vec::new()),
        };
        let cfg = PpoConfig {
            clip_vloss,
            norm_adv,
            ent_coef: 0.01,
            ..PpoConfig::default()
        };
        // burn: the objective in tensor ops, differentiated by autodiff.
        let t1 = |v: &Vec<f32>| Tensor::<1>::from_data(TensorData::new(v.clone(), [m]), &device);
        let mb = Minibatch {
            obs: Tensor::<2>::from_data(TensorData::new(obs.clone(), [m, obs_dim]), &device),
            critic_obs: (critic_extra > 0).then(|| {
                Tensor::<2>::from_data(
                    TensorData::new(critic_obs.clone(), [m, obs_dim + critic_extra]),
                    &device,
                )
            }),
            actions: Tensor::<2>::from_data(
                TensorData::new(actions.clone(), [m, act_dim]),
                &device,
            ),
            old_log_probs: t1(&old_lp),
            advantages: t1(&adv),
            returns: t1(&ret),
            old_values: t1(&old_v),
            cost: with_cost.then(|| (t1(&cost_ret), t1(&cost_old_v))),
        };
        let l = losses(&model, &mb, &cfg);
        let burn_total = l.total.clone().into_scalar::<f32>() as f64;
        let burn_policy = l.policy.clone().into_scalar::<f32>() as f64;
        let burn_clip = l.clip_fraction.clone().into_scalar::<f32>() as f64;
        let l_cost = l.cost_value.clone().map(|t| t.into_scalar::<f32>() as f64);
        let grads = GradientsParams::from_grads(l.total.backward(), &model);
        // The hand-derived pass on the same rows.
        let mut adv_n = adv.clone();
        if norm_adv {
            normalize_advantages(&mut adv_n);
        }
        let log_std: Vec<f32> = model.log_std.val().into_data().try_into_vec().unwrap();
        let mut data = minibatch(&rows, &adv_n, (obs_dim, act_dim), clip_vloss, 0.01);
        data.critic_obs =
            (critic_extra > 0).then_some((critic_obs.as_slice(), obs_dim + critic_extra));
        data.cost = with_cost.then_some(fused::CostTargets {
            returns: &cost_ret,
            old_values: &cost_old_v,
        });
        let actor = MlpParams::from_module(&model.actor);
        let critic = MlpParams::from_module(&model.critic);
        let g = with_team(1, |team| {
            fused::loss_and_grads_with_cost(
                &actor,
                &critic,
                &log_std,
                cost_params.as_ref(),
                &data,
                team,
            )
        });
        if with_cost {
            let burn_cost = l_cost.expect("a cost value term");
            assert!(g.cost_value_loss > 0.0);
            assert!(
                close(g.cost_value_loss, burn_cost, 1e-5),
                "cost value loss {} vs {burn_cost}",
                g.cost_value_loss
            );
        }
        assert!(
            close(g.total, burn_total, 1e-5),
            "total {} vs {burn_total}",
            g.total
        );
        assert!(close(g.policy_loss, burn_policy, 1e-5));
        // A ratio within float rounding of 1 ± ε may fall on either side: one row at most.
        assert!(
            (g.clip_fraction - burn_clip).abs() <= 1.0 / m as f64 + 1e-9,
            "clip fraction {} vs {burn_clip}",
            g.clip_fraction
        );
        assert!(
            g.clip_fraction > 0.05 && g.clip_fraction < 0.95,
            "{}",
            g.clip_fraction
        );
        // Every parameter's gradient, as a whole tensor, to 1e-5 relative.
        let rel = |ours: &[f32], theirs: Vec<f32>, what: &str| {
            let diff: f64 = ours
                .iter()
                .zip(&theirs)
                .map(|(a, b)| ((a - b) as f64).powi(2))
                .sum();
            let norm: f64 = theirs.iter().map(|b| (*b as f64).powi(2)).sum();
            assert_eq!(ours.len(), theirs.len(), "{what}");
            assert!(norm > 0.0, "{what}: zero gradient");
            assert!(
                (diff / norm).sqrt() < 1e-5,
                "{what}: relative error {}",
                (diff / norm).sqrt()
            );
        };
        let mut nets = vec![
            (&model.actor, &g.actor, "actor"),
            (&model.critic, &g.critic, "critic"),
        ];
        if let (Some(cc), Some(gc)) = (&model.cost_critic, &g.cost_critic) {
            nets.push((cc, gc, "cost critic"));
        }
        assert_eq!(with_cost, g.cost_critic.is_some());
        for (net, ours, name) in nets {
            for (k, l) in net.layers.iter().enumerate() {
                let w = grads
                    .get::<2>(l.weight.id)
                    .unwrap()
                    .into_data()
                    .try_into_vec()
                    .unwrap();
                rel(&ours.w[k], w, &format!("{name} W{}", k + 1));
                let b = grads
                    .get::<1>(l.bias.as_ref().unwrap().id)
                    .unwrap()
                    .into_data()
                    .try_into_vec()
                    .unwrap();
                rel(&ours.b[k], b, &format!("{name} b{}", k + 1));
            }
        }
        let ls = grads
            .get::<1>(model.log_std.id)
            .unwrap()
            .into_data()
            .try_into_vec()
            .unwrap();
        rel(&g.log_std, ls, "log_std");
    }
}

#[test]
fn the_gradient_does_not_depend_on_the_thread_count() {
    use workbench::agents::nn::flat::MlpParams;
    use workbench::agents::ppo::fused;
    let device = Device::flex().autodiff();
    let model = ActorCritic::new(26, 1, &ActorCritic::two_tanh(64), 0.0, 9, &device);
    let m = 1000;
    let rows = random_minibatch(&model, m, 77);
    let data = minibatch(&rows, &rows.3, (26, 1), true, 0.0);
    let actor = MlpParams::from_module(&model.actor);
    let critic = MlpParams::from_module(&model.critic);
    let bits = |g: &fused::LossGrads| {
        g.actor
            .values()
            .chain(g.critic.values())
            .chain(g.log_std.iter())
            .map(|x| x.to_bits())
            .chain([g.total.to_bits() as u32])
            .collect::<Vec<u32>>()
    };
    let grads = |threads: usize| {
        with_team(threads, |team| {
            fused::loss_and_grads(&actor, &critic, &[0.0], &data, team)
        })
    };
    let one = grads(1);
    for threads in [2, 3, 4, 6] {
        assert_eq!(bits(&one), bits(&grads(threads)), "{threads} threads");
    }
    // And a whole training: the same log with one thread and with two.
    let run = |threads: &str| {
        let exp = common::short_exp("static_circle", &[threads]);
        let mut t = Trainer::new(&exp.train_setup(), 3);
        (0..2)
            .map(|_| t.iterate().unwrap().without_wall_clock().bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(run("ppo.threads=1"), run("ppo.threads=2"));
}

#[test]
fn the_autodiff_path_computes_the_fast_paths_loss_and_gradient_on_its_shape() {
    use workbench::agents::nn::flat::MlpParams;
    use workbench::agents::ppo::fused;
    use workbench::agents::ppo::update::{autodiff_loss_and_grads, normalize_advantages};
    let device = Device::flex().autodiff();
    let (obs_dim, act_dim, m) = (26, 2, 200);
    let model = ActorCritic::new(
        obs_dim,
        act_dim,
        &ActorCritic::two_tanh(64),
        -0.3,
        4,
        &device,
    );
    let rows = random_minibatch(&model, m, 21);
    let mut adv = rows.3.clone();
    normalize_advantages(&mut adv);
    let data = minibatch(&rows, &adv, (obs_dim, act_dim), true, 0.01);
    let fast = with_team(1, |team| {
        fused::loss_and_grads(
            &MlpParams::from_module(&model.actor),
            &MlpParams::from_module(&model.critic),
            &model.log_std_values(),
            &data,
            team,
        )
    });
    let slow = autodiff_loss_and_grads(&model, &data);
    for (a, b, what) in [
        (fast.total, slow.total, "total"),
        (fast.policy_loss, slow.policy_loss, "policy"),
        (fast.value_loss, slow.value_loss, "value"),
        (fast.entropy, slow.entropy, "entropy"),
    ] {
        assert!(close(a, b, 1e-5 * (1.0 + b.abs())), "{what}: {a} vs {b}");
    }
    let (gf, gs) = (fast.tensors(), slow.tensors());
    assert_eq!(gf.len(), gs.len());
    for (k, (a, b)) in gf.iter().zip(&gs).enumerate() {
        let diff: f64 = a
            .iter()
            .zip(b.iter())
            .map(|(x, y)| ((x - y) as f64).powi(2))
            .sum();
        let norm: f64 = b.iter().map(|y| (*y as f64).powi(2)).sum();
        assert!(norm > 0.0, "tensor {k}: zero gradient");
        assert!(
            (diff / norm).sqrt() < 1e-5,
            "tensor {k}: relative error {}",
            (diff / norm).sqrt()
        );
    }
}
