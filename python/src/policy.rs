//! Trained policies (`load_policy`), the protocols for any policy (`evaluate`), `export`.

use crate::*;

/// A trained policy of any algorithm, loaded through the algorithm registry: the same policy
/// that `workbench eval` flies (for PPO the run's observation normaliser and actor).
#[pyclass(name = "Policy", module = "uas_workbench._native")]
pub(crate) struct PyPolicy {
    /// Behind a mutex: Python may share the object between threads.
    policy: std::sync::Mutex<Box<dyn Policy + Send>>,
    experiment: String,
    source: String,
    obs_dim: usize,
    act_dim: usize,
}

impl PyPolicy {
    fn lock(&self) -> std::sync::MutexGuard<'_, Box<dyn Policy + Send>> {
        // A panic cannot leave the policy half-updated: its state is per call.
        self.policy.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[pymethods]
impl PyPolicy {
    /// The name summaries give it (`ppo (<run>)`, as `workbench eval --policy <run>`).
    #[getter]
    fn name(&self) -> String {
        self.lock().name()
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
        let mut policy = self.lock();
        for (o, act) in x.chunks_exact(d).zip(y.chunks_exact_mut(a)) {
            if !policy.observe_act(o, act) {
                return Err(PyValueError::new_err(format!(
                    "{} does not act from observations alone",
                    policy.name()
                )));
            }
        }
        drop(policy);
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
pub(crate) fn load_policy(run: &str) -> PyResult<PyPolicy> {
    let (file, exp) = export::checkpoint_of(Path::new(run)).map_err(to_py)?;
    let (inner, header, _) = agents::load_policy(&file, &exp.scenario).map_err(to_py)?;
    let name = format!("{} ({run})", header.algorithm);
    Ok(PyPolicy {
        policy: std::sync::Mutex::new(Box::new(agents::Named { inner, name })),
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
pub(crate) fn evaluate(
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
        let inner = p.lock().fork().ok_or_else(|| {
            PyRuntimeError::new_err(format!("{}: the policy cannot be copied", p.source))
        })?;
        let name = name.clone().unwrap_or_else(|| inner.name());
        Box::new(agents::Named { inner, name })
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
pub(crate) fn export_policy(run: PathBuf, out: PathBuf) -> PyResult<(String, String)> {
    let e = export::export(&run, &out).map_err(to_py)?;
    Ok((
        e.weights.display().to_string(),
        e.description.display().to_string(),
    ))
}
