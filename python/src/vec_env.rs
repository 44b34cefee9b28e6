//! Many environments stepped together in one call, the outputs written into Python buffers.

use crate::env::success;
use crate::*;

/// Rows of the flag buffer of [`PyVecEnv`].
const FLAGS: usize = 5;
/// Rows of the float buffer.
const FLOATS: usize = 4;
/// Rows of the count buffer.
const COUNTS: usize = 2;

/// `n` environments stepped in one call, with Gymnasium 1.x's default autoreset
/// (`AutoresetMode.NEXT_STEP`): the step that ends an episode returns its last observation;
/// the next call resets that environment (its action is ignored) and returns the reset
/// observation with reward 0, not terminated, not truncated and the reset's info.
#[pyclass(name = "VecEnv", module = "uas_workbench._native")]
pub(crate) struct PyVecEnv {
    envs: Vec<MadeEnv>,
    obs_dim: usize,
    act_dim: usize,
    obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    /// terminated, truncated, conflict, goal_reached, is_success — one row of `n` each.
    flags: Vec<u8>,
    /// goal_distance_m, separation_m, min_separation_m, path_length_m.
    floats: Vec<f64>,
    /// steps, conflict_steps.
    counts: Vec<i64>,
    autoreset: Vec<bool>,
}

impl PyVecEnv {
    fn record(&mut self, i: usize, info: &StepInfo, terminated: bool, truncated: bool) {
        let n = self.envs.len();
        let flags = [
            terminated,
            truncated,
            info.conflict,
            info.goal_reached,
            success(info),
        ];
        for (k, f) in flags.into_iter().enumerate() {
            self.flags[k * n + i] = f as u8;
        }
        let floats = [
            info.goal_distance_m,
            info.separation_m,
            info.min_separation_m,
            info.path_length_m,
        ];
        for (k, x) in floats.into_iter().enumerate() {
            self.floats[k * n + i] = x as f64;
        }
        self.counts[i] = info.steps as i64;
        self.counts[n + i] = info.conflict_steps as i64;
    }

    /// Copies the current state into the caller's buffers.
    fn write_out(&self, py: Python<'_>, out: &Outputs<'_>) -> PyResult<()> {
        let n = self.envs.len();
        buffer::<f32>(out.obs, n * self.obs_dim, "obs")?.copy_from_slice(py, &self.obs)?;
        buffer::<u8>(out.flags, FLAGS * n, "flags")?.copy_from_slice(py, &self.flags)?;
        buffer::<f64>(out.floats, FLOATS * n, "floats")?.copy_from_slice(py, &self.floats)?;
        buffer::<i64>(out.counts, COUNTS * n, "counts")?.copy_from_slice(py, &self.counts)?;
        Ok(())
    }
}

/// The output buffers of a vector reset or step.
struct Outputs<'a> {
    obs: &'a Bound<'a, PyAny>,
    flags: &'a Bound<'a, PyAny>,
    floats: &'a Bound<'a, PyAny>,
    counts: &'a Bound<'a, PyAny>,
}

#[pymethods]
impl PyVecEnv {
    /// `randomize`: as `Env`'s, for every environment.
    #[new]
    #[pyo3(signature = (experiment, num_envs, randomize = true))]
    fn new(experiment: &PyExperiment, num_envs: usize, randomize: bool) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs must be >= 1"));
        }
        let exp = &experiment.exp;
        crate::single_ownship(exp)?;
        let (d, a) = (exp.scenario.observation_dim(), exp.scenario.action_dim());
        Ok(PyVecEnv {
            envs: (0..num_envs)
                .map(|i| {
                    let mut env = make_env(&exp.scenario, i as u64);
                    env.unwrapped_mut().randomize(randomize);
                    env
                })
                .collect(),
            obs_dim: d,
            act_dim: a,
            obs: vec![0.0; num_envs * d],
            actions: vec![0.0; num_envs * a],
            rewards: vec![0.0; num_envs],
            flags: vec![0; FLAGS * num_envs],
            floats: vec![0.0; FLOATS * num_envs],
            counts: vec![0; COUNTS * num_envs],
            autoreset: vec![false; num_envs],
        })
    }

    /// The curriculum's width from each environment's next reset on (`Env`'s).
    fn set_training_progress(&mut self, p: f64) -> PyResult<()> {
        let p = crate::env::progress(p)?;
        for e in &mut self.envs {
            e.unwrapped_mut().set_training_progress(p);
        }
        Ok(())
    }

    /// Number of environments.
    fn __len__(&self) -> usize {
        self.envs.len()
    }

    /// A copy in the same state (generators and pending autoresets included).
    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        PyVecEnv {
            envs: self.envs.clone(),
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            obs: self.obs.clone(),
            actions: self.actions.clone(),
            rewards: self.rewards.clone(),
            flags: self.flags.clone(),
            floats: self.floats.clone(),
            counts: self.counts.clone(),
            autoreset: self.autoreset.clone(),
        }
    }

    /// Resets the environments where `mask` (default: all) is true, environment `i` with
    /// `seeds[i]` (None: its stream continues). Writes every environment's current
    /// observation and facts into the buffers: `obs` float32 `n × obs_dim`, `flags` uint8
    /// `5 × n`, `floats` float64 `4 × n`, `counts` int64 `2 × n` (rows as in `step`).
    #[pyo3(signature = (seeds, obs, flags, floats, counts, mask = None))]
    #[allow(clippy::too_many_arguments)]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Vec<Option<u64>>,
        obs: &Bound<'py, PyAny>,
        flags: &Bound<'py, PyAny>,
        floats: &Bound<'py, PyAny>,
        counts: &Bound<'py, PyAny>,
        mask: Option<Vec<bool>>,
    ) -> PyResult<()> {
        let n = self.envs.len();
        if seeds.len() != n || mask.as_ref().is_some_and(|m| m.len() != n) {
            return Err(PyValueError::new_err(format!(
                "seeds and mask need one entry per environment ({n})"
            )));
        }
        let d = self.obs_dim;
        for i in 0..n {
            if mask.as_ref().is_some_and(|m| !m[i]) {
                continue;
            }
            let info = self.envs[i].reset(seeds[i], &mut self.obs[i * d..(i + 1) * d]);
            self.autoreset[i] = false;
            self.rewards[i] = 0.0;
            self.record(i, &info, false, false);
        }
        self.write_out(
            py,
            &Outputs {
                obs,
                flags,
                floats,
                counts,
            },
        )
    }

    /// Steps every environment with its row of `actions` (float32 `n × act_dim`), resetting
    /// those whose episode ended at the previous step instead (next-step autoreset). Writes
    /// `obs`, `rewards` (float32 `n`), `flags` rows terminated, truncated, conflict,
    /// goal_reached, is_success; `floats` rows goal_distance_m, separation_m,
    /// min_separation_m, path_length_m; `counts` rows steps, conflict_steps.
    #[allow(clippy::too_many_arguments)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
        obs: &Bound<'py, PyAny>,
        rewards: &Bound<'py, PyAny>,
        flags: &Bound<'py, PyAny>,
        floats: &Bound<'py, PyAny>,
        counts: &Bound<'py, PyAny>,
    ) -> PyResult<()> {
        let n = self.envs.len();
        buffer::<f32>(actions, n * self.act_dim, "actions")?
            .copy_to_slice(py, &mut self.actions)?;
        let rewards_out = buffer::<f32>(rewards, n, "rewards")?;
        py.detach(|| self.step_all());
        rewards_out.copy_from_slice(py, &self.rewards)?;
        self.write_out(
            py,
            &Outputs {
                obs,
                flags,
                floats,
                counts,
            },
        )
    }
}

impl PyVecEnv {
    fn step_all(&mut self) {
        let (d, a) = (self.obs_dim, self.act_dim);
        for i in 0..self.envs.len() {
            let obs = &mut self.obs[i * d..(i + 1) * d];
            if self.autoreset[i] {
                let info = self.envs[i].reset(None, obs);
                self.autoreset[i] = false;
                self.rewards[i] = 0.0;
                self.record(i, &info, false, false);
            } else {
                let t = self.envs[i].step(&self.actions[i * a..(i + 1) * a], obs);
                self.autoreset[i] = t.done();
                self.rewards[i] = t.reward;
                self.record(i, &t.info, t.terminated, t.truncated);
            }
        }
    }
}
