//! `uas_workbench._native`: the workbench's experiments, environments, protocols and trained
//! policies for Python. Every object here wraps the Rust type that the `workbench` binary
//! uses — one implementation of each environment, of override validation, of the protocols
//! and of the policy's forward pass. The Gymnasium classes are the small Python layer in
//! `uas_workbench/__init__.py`.
//!
//! Arrays cross as Python buffers (numpy arrays allocated by the Python layer, filled here),
//! so no `numpy` crate is needed and the dependency tree adds no feature to any crate the
//! workbench builds.

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use pyo3::buffer::{Element, PyBuffer};
use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyDict};
use rapier2d::math::Vector;

use workbench::Error;
use workbench::agents::ppo::PpoPolicy;
use workbench::agents::{self, Policy};
use workbench::app::export;
use workbench::app::run_dir;
use workbench::experiment::{self, Experiment};
use workbench::protocol;
use workbench::sim::scenario::ActionMode;
use workbench::sim::{Env, MadeEnv, StepInfo, UasEnv, make_env};

/// The workbench's error as the Python exception a caller expects: bad input (unknown
/// experiment, malformed or out-of-range override, bad checkpoint) is a `ValueError` with the
/// CLI's message, I/O an `OSError`, the rest a `RuntimeError`.
fn to_py(e: Error) -> PyErr {
    match e {
        Error::Io { .. } => PyOSError::new_err(e.to_string()),
        Error::Runtime(_) => PyRuntimeError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// A buffer of `T` with exactly `n` items, or a `ValueError` naming `what`.
fn buffer<T: Element>(obj: &Bound<'_, PyAny>, n: usize, what: &str) -> PyResult<PyBuffer<T>> {
    let buf = PyBuffer::<T>::get(obj)?;
    if buf.item_count() != n {
        return Err(PyValueError::new_err(format!(
            "{what} has {} values, expected {n}",
            buf.item_count()
        )));
    }
    Ok(buf)
}

/// An experiment: a file or built-in case with `--set` overrides applied and validated.
#[pyclass(name = "Experiment", module = "uas_workbench._native", frozen)]
struct PyExperiment {
    exp: Arc<Experiment>,
}

#[pymethods]
impl PyExperiment {
    /// The experiment's name.
    #[getter]
    fn name(&self) -> &str {
        &self.exp.scenario.name
    }
    /// Its one-line summary.
    #[getter]
    fn summary(&self) -> &str {
        &self.exp.scenario.summary
    }
    /// Length of the observation vector.
    #[getter]
    fn observation_dim(&self) -> usize {
        self.exp.scenario.observation_dim()
    }
    /// Length of the action vector (heading change, then speed with speed control).
    #[getter]
    fn action_dim(&self) -> usize {
        self.exp.scenario.action_dim()
    }
    /// The observation's components in order (`obstacle0.p_y`, `intruder2.vref_x`, …).
    #[getter]
    fn observation_components(&self) -> Vec<String> {
        export::observation_components(&self.exp)
    }
    /// Steps after which an episode is truncated (`episode.max_steps`).
    #[getter]
    fn max_steps(&self) -> u32 {
        self.exp.scenario.episode.max_steps
    }
    /// Seconds per step.
    #[getter]
    fn dt_s(&self) -> f64 {
        self.exp.scenario.dynamics.dt_s
    }
    /// Separation standard (m).
    #[getter]
    fn separation_m(&self) -> f64 {
        self.exp.scenario.safety.separation_m
    }
    /// Episodes of the test protocol.
    #[getter]
    fn protocol_episodes(&self) -> usize {
        self.exp.scenario.protocol_episodes()
    }
    /// `"mean"` or `"sampled"`: how the protocol has a policy act.
    #[getter]
    fn evaluation_actions(&self) -> &'static str {
        match self.exp.scenario.evaluation.actions {
            ActionMode::Mean => "mean",
            ActionMode::Sampled => "sampled",
        }
    }
    /// The resolved experiment as TOML (what a run writes into `config.toml`).
    fn to_toml(&self) -> String {
        self.exp.to_toml()
    }
    fn __repr__(&self) -> String {
        format!("Experiment({:?})", self.exp.scenario.name)
    }
    /// Immutable: a copy is the same object.
    fn __deepcopy__(slf: Py<Self>, _memo: &Bound<'_, PyAny>) -> Py<Self> {
        slf
    }
    /// Pickles as its resolved TOML (validated again when loaded).
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String, String))> {
        let f = slf
            .py()
            .import("uas_workbench._native")?
            .getattr("experiment_from_toml")?;
        let exp = &slf.get().exp;
        Ok((f, (exp.to_toml(), exp.scenario.name.clone())))
    }
}

/// An experiment from its TOML text (`Experiment.to_toml`), validated; `origin` names it in
/// error messages.
#[pyfunction]
fn experiment_from_toml(text: String, origin: String) -> PyResult<PyExperiment> {
    let source = experiment::Source {
        origin: format!("experiment `{origin}`"),
        text,
    };
    let exp = experiment::from_source(&source, &[]).map_err(to_py)?;
    Ok(PyExperiment { exp: Arc::new(exp) })
}

/// Loads an experiment by name (`<experiments_dir>/<name>.toml`, else a built-in case) or
/// TOML path and applies `overrides` (`"key=value"`, as `--set`), validated like the CLI.
#[pyfunction]
#[pyo3(signature = (experiment, overrides = Vec::new(), experiments_dir = None))]
fn load_experiment(
    experiment: &str,
    overrides: Vec<String>,
    experiments_dir: Option<PathBuf>,
) -> PyResult<PyExperiment> {
    let dir = experiments_dir.unwrap_or_else(|| PathBuf::from("experiments"));
    let exp = experiment::load(experiment, &dir, &overrides).map_err(to_py)?;
    Ok(PyExperiment { exp: Arc::new(exp) })
}

/// Names of the experiments built into the library (the six paper cases).
#[pyfunction]
fn builtin_experiments() -> Vec<&'static str> {
    experiment::BUILTIN.iter().map(|(n, _)| *n).collect()
}

/// Names of every experiment: the `.toml` files of `experiments_dir` and the built-in cases.
#[pyfunction]
#[pyo3(signature = (experiments_dir = None))]
fn available_experiments(experiments_dir: Option<PathBuf>) -> Vec<String> {
    experiment::available(&experiments_dir.unwrap_or_else(|| PathBuf::from("experiments")))
}

/// `(name, description)` of every classical baseline.
#[pyfunction]
fn baselines() -> Vec<(&'static str, &'static str)> {
    agents::BASELINES
        .iter()
        .map(|b| (b.name, b.about))
        .collect()
}

/// The step's facts as the `info` dict of a Gymnasium step.
fn info_dict<'py>(py: Python<'py>, i: &StepInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item(intern!(py, "steps"), i.steps)?;
    d.set_item(intern!(py, "goal_distance_m"), i.goal_distance_m as f64)?;
    d.set_item(intern!(py, "separation_m"), i.separation_m as f64)?;
    d.set_item(intern!(py, "min_separation_m"), i.min_separation_m as f64)?;
    d.set_item(intern!(py, "conflict"), i.conflict)?;
    d.set_item(intern!(py, "conflict_steps"), i.conflict_steps)?;
    d.set_item(intern!(py, "goal_reached"), i.goal_reached)?;
    d.set_item(intern!(py, "path_length_m"), i.path_length_m as f64)?;
    d.set_item(intern!(py, "is_success"), success(i))?;
    Ok(d)
}

/// The protocol's success: the goal reached without any conflict step.
fn success(i: &StepInfo) -> bool {
    i.goal_reached && i.conflict_steps == 0
}

fn vector(p: Option<(f64, f64)>) -> Option<Vector> {
    p.map(|(x, y)| Vector::new(x as f32, y as f32))
}

/// The ground truth of the core environment, for plotting and classical controllers.
fn state_dict<'py>(py: Python<'py>, env: &UasEnv) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let p = env.position();
    let s = env.start();
    let g = env.goal();
    d.set_item("position_m", (p.x as f64, p.y as f64))?;
    d.set_item("start_m", (s.x as f64, s.y as f64))?;
    d.set_item("goal_m", (g.x as f64, g.y as f64))?;
    d.set_item("heading_rad", env.heading() as f64)?;
    d.set_item("speed_mps", env.speed() as f64)?;
    let intruders: Vec<(f64, f64, f64, f64)> = env
        .intruders()
        .iter()
        .map(|i| {
            (
                i.position.x as f64,
                i.position.y as f64,
                i.velocity.x as f64,
                i.velocity.y as f64,
            )
        })
        .collect();
    d.set_item("intruders", intruders)?;
    Ok(d)
}

/// One environment: the experiment's `UasEnv` under its time limit (`sim::make_env`).
#[pyclass(name = "Env", module = "uas_workbench._native")]
struct PyEnv {
    env: MadeEnv,
    obs: Vec<f32>,
    action: Vec<f32>,
}

#[pymethods]
impl PyEnv {
    #[new]
    fn new(experiment: &PyExperiment, seed: u64) -> Self {
        let exp = &experiment.exp;
        PyEnv {
            env: make_env(&exp.scenario, seed),
            obs: vec![0.0; exp.scenario.observation_dim()],
            action: vec![0.0; exp.scenario.action_dim()],
        }
    }

    /// Starts an episode: `seed` reseeds the generator (else its stream continues), `start`
    /// fixes the ownship's start (m) as the static protocols do. Writes the observation into
    /// `obs` (float32 buffer) and returns the info dict.
    #[pyo3(signature = (obs, seed = None, start = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
        seed: Option<u64>,
        start: Option<(f64, f64)>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let out = buffer::<f32>(obs, self.obs.len(), "obs")?;
        self.env.unwrapped_mut().set_next_start(vector(start));
        let info = self.env.reset(seed, &mut self.obs);
        out.copy_from_slice(py, &self.obs)?;
        info_dict(py, &info)
    }

    /// One step with `action` (float32 buffer; clipped to [-1, 1]). Writes the observation
    /// into `obs`; returns `(reward, terminated, truncated, info)`.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
        obs: &Bound<'py, PyAny>,
    ) -> PyResult<(f32, bool, bool, Bound<'py, PyDict>)> {
        buffer::<f32>(action, self.action.len(), "action")?.copy_to_slice(py, &mut self.action)?;
        let out = buffer::<f32>(obs, self.obs.len(), "obs")?;
        let t = self.env.step(&self.action, &mut self.obs);
        out.copy_from_slice(py, &self.obs)?;
        Ok((t.reward, t.terminated, t.truncated, info_dict(py, &t.info)?))
    }

    /// The ground truth now: positions (m), heading (rad), speed (m/s), intruders
    /// `(x, y, vx, vy)`.
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        state_dict(py, self.env.unwrapped())
    }

    /// A copy in the same state (generator included): it continues as this one would.
    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        PyEnv {
            env: self.env.clone(),
            obs: self.obs.clone(),
            action: self.action.clone(),
        }
    }
}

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
struct PyVecEnv {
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
    #[new]
    fn new(experiment: &PyExperiment, num_envs: usize) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs must be >= 1"));
        }
        let exp = &experiment.exp;
        let (d, a) = (exp.scenario.observation_dim(), exp.scenario.action_dim());
        Ok(PyVecEnv {
            envs: (0..num_envs)
                .map(|i| make_env(&exp.scenario, i as u64))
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

/// A trained PPO policy: the run's observation normaliser and actor, the same
/// `agents::ppo::PpoPolicy` that `workbench eval` flies.
#[pyclass(name = "Policy", module = "uas_workbench._native")]
struct PyPolicy {
    policy: PpoPolicy,
    experiment: String,
    source: String,
    obs_dim: usize,
    act_dim: usize,
}

#[pymethods]
impl PyPolicy {
    /// The name summaries give it (`ppo (<run>)`, as `workbench eval --policy <run>`).
    #[getter]
    fn name(&self) -> String {
        self.policy.name()
    }
    /// The experiment it was trained on.
    #[getter]
    fn experiment(&self) -> &str {
        &self.experiment
    }
    /// The checkpoint file.
    #[getter]
    fn source(&self) -> &str {
        &self.source
    }
    /// Length of an observation.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    /// Length of an action.
    #[getter]
    fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Deterministic actions (the Gaussian's mean, normaliser included) of `n` raw
    /// observations (float32 buffer `n × obs_dim`) into `out` (float32 `n × act_dim`).
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
        out: &Bound<'py, PyAny>,
    ) -> PyResult<()> {
        let input = PyBuffer::<f32>::get(obs)?;
        let (d, a) = (self.obs_dim, self.act_dim);
        if input.item_count() % d != 0 {
            return Err(PyValueError::new_err(format!(
                "obs has {} values, not a multiple of the observation length {d}",
                input.item_count()
            )));
        }
        let n = input.item_count() / d;
        let output = buffer::<f32>(out, n * a, "out")?;
        let x = input.to_vec(py)?;
        let mut y = vec![0.0f32; n * a];
        for (o, act) in x.chunks_exact(d).zip(y.chunks_exact_mut(a)) {
            self.policy.mean_action(o, act);
        }
        output.copy_from_slice(py, &y)
    }

    fn __repr__(&self) -> String {
        format!(
            "Policy({:?}, experiment={:?})",
            self.source, self.experiment
        )
    }
}

/// Loads the trained policy of a run directory (its `checkpoint.ckpt`) or of a checkpoint
/// file in one (e.g. `best.ckpt`), checked against the run's `config.toml`.
#[pyfunction]
fn load_policy(run: &str) -> PyResult<PyPolicy> {
    let (file, exp) = export::checkpoint_of(Path::new(run)).map_err(to_py)?;
    let mut policy = PpoPolicy::load(&file, &exp.scenario).map_err(to_py)?;
    policy.set_name(format!("ppo ({run})"));
    Ok(PyPolicy {
        policy,
        experiment: exp.scenario.name.clone(),
        source: file.display().to_string(),
        obs_dim: exp.scenario.observation_dim(),
        act_dim: exp.scenario.action_dim(),
    })
}

/// A Python callable as a [`Policy`]: called with the observation (a writable bytearray of
/// float32, which the Python layer views as a numpy array) and returning a float32 buffer of
/// the action. Its first exception stops the protocol and is raised by `evaluate`.
struct CallablePolicy<'py, 'a> {
    py: Python<'py>,
    f: Bound<'py, PyAny>,
    name: String,
    error: &'a RefCell<Option<PyErr>>,
}

impl CallablePolicy<'_, '_> {
    fn call(&self, obs: &[f32], action: &mut [f32]) -> PyResult<()> {
        let bytes: Vec<u8> = obs.iter().flat_map(|v| v.to_le_bytes()).collect();
        let ret = self.f.call1((PyByteArray::new(self.py, &bytes),))?;
        buffer::<f32>(&ret, action.len(), "the policy's action")?.copy_to_slice(self.py, action)
    }
}

impl Policy for CallablePolicy<'_, '_> {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn act(&mut self, _env: &UasEnv, obs: &[f32], action: &mut [f32]) {
        if self.error.borrow().is_some() {
            // The episode in flight finishes without calling back; the protocol stops next.
            action.fill(0.0);
            return;
        }
        if let Err(e) = self.call(obs, action) {
            action.fill(0.0);
            *self.error.borrow_mut() = Some(e);
        }
    }
}

/// Runs the experiment's test protocol with `policy` — a loaded [`PyPolicy`], a baseline
/// name, a run directory or checkpoint path, or (with `callable=True`) a Python callable —
/// and returns the summary `workbench eval` writes to `eval_summary.json`, as JSON text.
/// `name` renames the policy in the summary. Ctrl-C stops it between episodes.
#[pyfunction]
#[pyo3(signature = (experiment, policy, callable = false, name = None))]
fn evaluate(
    py: Python<'_>,
    experiment: &PyExperiment,
    policy: &Bound<'_, PyAny>,
    callable: bool,
    name: Option<String>,
) -> PyResult<String> {
    let exp = &experiment.exp;
    let error: RefCell<Option<PyErr>> = RefCell::new(None);
    let mut boxed: Box<dyn Policy + '_> = if callable {
        Box::new(CallablePolicy {
            py,
            f: policy.clone(),
            name: name.clone().unwrap_or_else(|| "python".into()),
            error: &error,
        })
    } else if let Ok(p) = policy.cast::<PyPolicy>() {
        let p = p.borrow();
        // The check every checkpoint's policy meets: any experiment of the same layout,
        // with a warning when it was trained on another.
        let note = workbench::agents::checkpoint::check_layout(
            &p.experiment,
            p.obs_dim,
            p.act_dim,
            &exp.scenario,
        )
        .map_err(|message| {
            to_py(Error::Checkpoint {
                path: PathBuf::from(&p.source),
                message,
            })
        })?;
        if let Some(note) = note {
            let warnings = py.import("warnings")?;
            warnings.call_method1("warn", (format!("{}: {note}", p.source),))?;
        }
        let mut p = p.policy.clone();
        if let Some(n) = &name {
            p.set_name(n.clone());
        }
        Box::new(p)
    } else {
        let spec: String = policy.extract()?;
        run_dir::resolve_policy(&spec, exp, name.clone())
            .map_err(to_py)?
            .0
    };
    let stop = || {
        if error.borrow().is_some() {
            return true;
        }
        if let Err(e) = py.check_signals() {
            *error.borrow_mut() = Some(e);
            return true;
        }
        false
    };
    let result = protocol::evaluate_until(exp, boxed.as_mut(), &stop);
    drop(boxed);
    match result {
        Some((summary, _)) => serde_json::to_string(&summary)
            .map_err(|e| PyRuntimeError::new_err(format!("serialising the summary: {e}"))),
        None => Err(error
            .into_inner()
            .unwrap_or_else(|| PyRuntimeError::new_err("evaluation stopped"))),
    }
}

/// `workbench export`: writes `policy.safetensors` and `policy.json` for the policy of `run`
/// into `out`; returns their paths.
#[pyfunction]
fn export_policy(run: PathBuf, out: PathBuf) -> PyResult<(String, String)> {
    let e = export::export(&run, &out).map_err(to_py)?;
    Ok((
        e.weights.display().to_string(),
        e.description.display().to_string(),
    ))
}

/// The workbench's experiments, environments, protocols and trained policies (Rust).
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyExperiment>()?;
    m.add_class::<PyEnv>()?;
    m.add_class::<PyVecEnv>()?;
    m.add_class::<PyPolicy>()?;
    m.add_function(wrap_pyfunction!(load_experiment, m)?)?;
    m.add_function(wrap_pyfunction!(experiment_from_toml, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_experiments, m)?)?;
    m.add_function(wrap_pyfunction!(available_experiments, m)?)?;
    m.add_function(wrap_pyfunction!(baselines, m)?)?;
    m.add_function(wrap_pyfunction!(load_policy, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(export_policy, m)?)?;
    m.add(
        "FLAG_ROWS",
        [
            "terminated",
            "truncated",
            "conflict",
            "goal_reached",
            "is_success",
        ],
    )?;
    m.add(
        "FLOAT_ROWS",
        [
            "goal_distance_m",
            "separation_m",
            "min_separation_m",
            "path_length_m",
        ],
    )?;
    m.add("COUNT_ROWS", ["steps", "conflict_steps"])?;
    Ok(())
}
