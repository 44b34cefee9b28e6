//! Generalised advantage estimation (Schulman et al. 2016), with Gymnasium's distinction:
//! a terminated episode bootstraps nothing, a truncated one bootstraps from the value of its
//! final observation.

/// One rollout's per-step data, laid out `[step][env]`.
pub struct GaeInput<'a> {
    /// Environments per step.
    pub num_envs: usize,
    /// (Scaled) rewards.
    pub rewards: &'a [f32],
    /// V(s_t) under the rollout critic.
    pub values: &'a [f32],
    /// The step ended its episode inside the MDP.
    pub terminated: &'a [bool],
    /// The step was cut by the time limit.
    pub truncated: &'a [bool],
    /// V(final observation) where `truncated`, anything elsewhere.
    pub final_values: &'a [f32],
    /// V(observation after the last step), per environment.
    pub last_values: &'a [f32],
    /// Discount γ.
    pub gamma: f32,
    /// GAE λ.
    pub lambda: f32,
}

/// Returns `(advantages, returns)`, `returns = advantages + values`.
///
/// δ_t = r_t + γ·V_next − V(s_t), with V_next = 0 on termination, V(final obs) on truncation,
/// V(s_{t+1}) otherwise; A_t = δ_t + γλ·A_{t+1}, the chain cut at every episode end.
pub fn gae(x: &GaeInput<'_>) -> (Vec<f32>, Vec<f32>) {
    let n = x.num_envs;
    let len = x.rewards.len();
    let steps = len / n;
    let mut adv = vec![0.0f32; len];
    for e in 0..n {
        let mut next_adv = 0.0f32;
        for t in (0..steps).rev() {
            let k = t * n + e;
            let (next_value, carry) = if x.terminated[k] {
                (0.0, 0.0)
            } else if x.truncated[k] {
                (x.final_values[k], 0.0)
            } else if t + 1 == steps {
                (x.last_values[e], 1.0)
            } else {
                (x.values[k + n], 1.0)
            };
            let delta = x.rewards[k] + x.gamma * next_value - x.values[k];
            next_adv = delta + x.gamma * x.lambda * carry * next_adv;
            adv[k] = next_adv;
        }
    }
    let returns = adv.iter().zip(x.values).map(|(a, v)| a + v).collect();
    (adv, returns)
}
