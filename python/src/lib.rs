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
use workbench::agents::{self, Policy};
use workbench::app::export;
use workbench::app::run_dir;
use workbench::experiment::{self, Experiment};
use workbench::protocol;
use workbench::sim::scenario::ActionMode;
use workbench::sim::{Env, MadeEnv, StepInfo, UasEnv, make_env};

mod env;
mod multi;
mod policy;
mod vec_env;

use env::PyEnv;
use multi::PyMultiEnv;
use policy::{PyPolicy, evaluate, export_policy, load_policy};
use vec_env::PyVecEnv;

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

/// `Ok` for a single-ownship experiment; a multi-agent one (`[[aircraft]]`) is a
/// `ValueError` pointing at the parallel environment.
fn single_ownship(exp: &Experiment) -> PyResult<()> {
    if exp.scenario.is_multi() {
        return Err(PyValueError::new_err(format!(
            "experiment `{}` lists [[aircraft]]: fly it with uas_workbench.parallel_env (PettingZoo) \
             or uas_workbench.MultiEnv",
            exp.scenario.name
        )));
    }
    Ok(())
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

/// The workbench's experiments, environments, protocols and trained policies (Rust).
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyExperiment>()?;
    m.add_class::<PyEnv>()?;
    m.add_class::<PyVecEnv>()?;
    m.add_class::<PyMultiEnv>()?;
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
