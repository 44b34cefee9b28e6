//! A multi-agent scenario's environment (`uas_workbench._native.MultiEnv`): the workbench's
//! `MultiEnv`, every learning aircraft an agent, the others flown by their `[[aircraft]]`
//! controllers here in Rust. The PettingZoo `ParallelEnv` is the Python layer's.

use workbench::sim::MultiEnv;

use crate::env::info_dict;
use crate::*;

/// The agents' observations, rewards and flags of one step, as lists in agent order, with
/// `None` for an agent that did not fly it.
type StepLists = (
    Vec<Option<Vec<f32>>>,
    Vec<Option<f32>>,
    Vec<Option<bool>>,
    Vec<Option<bool>>,
);

/// Each agent's first observation and info of an episode.
type ResetLists<'py> = (Vec<Vec<f32>>, Vec<Bound<'py, PyDict>>);

/// One multi-agent episode at a time.
#[pyclass(name = "MultiEnv", module = "uas_workbench._native")]
pub(crate) struct PyMultiEnv {
    env: MultiEnv,
    /// The other aircraft's controllers (a mutex: a pyclass is shared between threads).
    pilots: std::sync::Mutex<Vec<Option<Box<dyn Policy + Send>>>>,
    actions: Vec<f32>,
}

#[pymethods]
impl PyMultiEnv {
    /// The environment of `experiment` (which must list `[[aircraft]]`), seeded with `seed`.
    #[new]
    fn new(experiment: &crate::PyExperiment, seed: u64) -> PyResult<Self> {
        let exp = experiment.exp.clone();
        if !exp.scenario.is_multi() {
            return Err(PyValueError::new_err(format!(
                "experiment `{}` lists no [[aircraft]]: use UasEnv for a single ownship",
                exp.scenario.name
            )));
        }
        let pilots = agents::aircraft_pilots(&exp.scenario, &exp.baselines);
        let env = MultiEnv::new(exp.scenario.clone(), seed);
        let actions = vec![0.0; env.aircraft_count() * env.action_dim()];
        Ok(PyMultiEnv {
            env,
            pilots: std::sync::Mutex::new(pilots),
            actions,
        })
    }

    /// The learning aircraft's indices in the `[[aircraft]]` list: the agents, in order.
    #[getter]
    fn learners(&self) -> Vec<usize> {
        self.env.learners().to_vec()
    }

    /// Number of aircraft (learners and the others).
    #[getter]
    fn aircraft_count(&self) -> usize {
        self.env.aircraft_count()
    }

    /// Starts an episode (`seed`: reseed, else continue the streams); each agent's
    /// observation and info.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<ResetLists<'py>> {
        let infos = self.env.reset(seed);
        let learners = self.env.learners().to_vec();
        let obs = learners
            .iter()
            .map(|&k| self.env.observation(k).to_vec())
            .collect();
        let infos = learners
            .iter()
            .map(|&k| info_dict(py, &infos[k]))
            .collect::<PyResult<_>>()?;
        Ok((obs, infos))
    }

    /// Steps the episode: `actions[i]` for agent `i` (ignored where it has left). Returns per
    /// agent its observation, reward, terminated and truncated flags (`None` for an agent
    /// that did not fly this step) and its info (`None` likewise).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: Vec<Vec<f32>>,
    ) -> PyResult<(StepLists, Vec<Option<Bound<'py, PyDict>>>)> {
        if self.env.done() {
            return Err(PyRuntimeError::new_err(
                "step after the episode ended: call reset first",
            ));
        }
        let a = self.env.action_dim();
        let learners = self.env.learners().to_vec();
        if actions.len() != learners.len() {
            return Err(PyValueError::new_err(format!(
                "{} actions for {} agents",
                actions.len(),
                learners.len()
            )));
        }
        for (act, &k) in actions.iter().zip(&learners) {
            if act.len() != a {
                return Err(PyValueError::new_err(format!(
                    "an action has {} values, expected {a}",
                    act.len()
                )));
            }
            self.actions[k * a..(k + 1) * a].copy_from_slice(act);
        }
        let mut pilots = self
            .pilots
            .lock()
            .map_err(|_| PyRuntimeError::new_err("a controller panicked earlier"))?;
        for k in 0..self.env.aircraft_count() {
            if let (true, Some(p)) = (self.env.flying(k), pilots[k].as_mut()) {
                p.act(
                    self.env.aircraft(k),
                    self.env.observation(k),
                    &mut self.actions[k * a..(k + 1) * a],
                );
            }
        }
        self.env.step(&self.actions);
        let mut lists: StepLists = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut infos = Vec::new();
        for &k in &learners {
            match self.env.transition(k) {
                Some(t) => {
                    lists.0.push(Some(self.env.observation(k).to_vec()));
                    lists.1.push(Some(t.reward));
                    lists.2.push(Some(t.terminated));
                    lists.3.push(Some(t.truncated));
                    infos.push(Some(info_dict(py, &t.info)?));
                }
                None => {
                    lists.0.push(None);
                    lists.1.push(None);
                    lists.2.push(None);
                    lists.3.push(None);
                    infos.push(None);
                }
            }
        }
        Ok((lists, infos))
    }

    /// Whether aircraft `k` is still in the airspace.
    fn flying(&self, k: usize) -> bool {
        k < self.env.aircraft_count() && self.env.flying(k)
    }

    /// Every aircraft's position (m), heading (rad), speed (m/s) and goal (m), and the
    /// scripted intruders' positions: the ground truth for plotting.
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let aircraft: Vec<(f64, f64, f64, f64, f64, f64)> = (0..self.env.aircraft_count())
            .map(|k| {
                let e = self.env.aircraft(k);
                let (p, g) = (e.position(), e.goal());
                (
                    p.x as f64,
                    p.y as f64,
                    e.heading() as f64,
                    e.speed() as f64,
                    g.x as f64,
                    g.y as f64,
                )
            })
            .collect();
        d.set_item("aircraft", aircraft)?;
        let intruders: Vec<(f64, f64)> = self
            .env
            .intruders()
            .iter()
            .map(|i| (i.position.x as f64, i.position.y as f64))
            .collect();
        d.set_item("intruders", intruders)?;
        d.set_item("steps", self.env.steps())?;
        Ok(d)
    }
}
