//! One environment (`uas_workbench.UasEnv`'s core): reset, step, info and state as Python
//! objects.

use crate::*;

/// The step's facts as the `info` dict of a Gymnasium step.
pub(crate) fn info_dict<'py>(py: Python<'py>, i: &StepInfo) -> PyResult<Bound<'py, PyDict>> {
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
pub(crate) fn success(i: &StepInfo) -> bool {
    i.goal_reached && i.conflict_steps == 0
}

/// Training progress as the caller gave it: a number in [0, 1].
pub(crate) fn progress(p: f64) -> PyResult<f64> {
    if (0.0..=1.0).contains(&p) {
        Ok(p)
    } else {
        Err(PyValueError::new_err(format!(
            "training progress must be in [0, 1] (steps done over the budget), got {p}"
        )))
    }
}

pub(crate) fn vector(p: Option<(f64, f64)>) -> Option<Vector> {
    p.map(|(x, y)| Vector::new(x as f32, y as f32))
}

/// The ground truth of the core environment, for plotting and classical controllers.
pub(crate) fn state_dict<'py>(py: Python<'py>, env: &UasEnv) -> PyResult<Bound<'py, PyDict>> {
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
pub(crate) struct PyEnv {
    env: MadeEnv,
    obs: Vec<f32>,
    action: Vec<f32>,
    /// The experiment (for drawing frames).
    exp: Arc<Experiment>,
    /// The episode so far, for `render`: the ownship's and each intruder's positions (m),
    /// the last step's conflict flag and separation.
    own_trail: Vec<(f64, f64)>,
    intruder_trails: Vec<Vec<(f64, f64)>>,
    conflict: bool,
    separation_m: f64,
}

impl PyEnv {
    /// Starts the episode's trails at the current state.
    fn start_trails(&mut self, info: &StepInfo) {
        self.own_trail.clear();
        self.intruder_trails.clear();
        self.push_trails(info);
    }

    /// Appends the current positions to the trails.
    fn push_trails(&mut self, info: &StepInfo) {
        let env = self.env.unwrapped();
        let p = env.position();
        self.own_trail.push((p.x as f64, p.y as f64));
        let intruders = env.intruders();
        self.intruder_trails.resize(intruders.len(), Vec::new());
        for (trail, i) in self.intruder_trails.iter_mut().zip(intruders) {
            trail.push((i.position.x as f64, i.position.y as f64));
        }
        self.conflict = info.conflict;
        self.separation_m = info.separation_m as f64;
    }
}

#[pymethods]
impl PyEnv {
    /// `randomize`: resets draw the scenario's distributions (`UasEnv::randomize`), at the
    /// full width until [`PyEnv::set_training_progress`] says otherwise.
    #[new]
    #[pyo3(signature = (experiment, seed, randomize = true))]
    fn new(experiment: &PyExperiment, seed: u64, randomize: bool) -> PyResult<Self> {
        let exp = &experiment.exp;
        crate::single_ownship(exp)?;
        let mut env = make_env(&exp.scenario, seed);
        env.unwrapped_mut().randomize(randomize);
        Ok(PyEnv {
            env,
            obs: vec![0.0; exp.scenario.observation_dim()],
            action: vec![0.0; exp.scenario.action_dim()],
            exp: exp.clone(),
            own_trail: Vec::new(),
            intruder_trails: Vec::new(),
            conflict: false,
            separation_m: f64::INFINITY,
        })
    }

    /// The curriculum's width from the next reset on: `p` is training's progress in [0, 1]
    /// (`UasEnv::set_training_progress`).
    fn set_training_progress(&mut self, p: f64) -> PyResult<()> {
        self.env.unwrapped_mut().set_training_progress(progress(p)?);
        Ok(())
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
        self.start_trails(&info);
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
        self.push_trails(&t.info);
        Ok((t.reward, t.terminated, t.truncated, info_dict(py, &t.info)?))
    }

    /// The episode so far as an RGB frame — the airspace, every track, the aircraft and the
    /// separation rings, drawn by the workbench's figure code — `plot_w` pixels wide:
    /// `(height, width, bytes)` with `height × width × 3` bytes, row-major.
    #[pyo3(signature = (plot_w = 380))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        plot_w: u32,
    ) -> PyResult<(u32, u32, Bound<'py, pyo3::types::PyBytes>)> {
        use workbench::app::figures::frame::{self, Frame, IntruderFrame};
        let env = self.env.unwrapped();
        let exp = &self.exp;
        let p = env.position();
        let frame = Frame {
            caption: format!(
                "{}  t = {} s",
                exp.name(),
                self.own_trail.len().saturating_sub(1) as f64 * exp.scenario.dynamics.dt_s
            ),
            own_trail: self.own_trail.clone(),
            own: (p.x as f64, p.y as f64),
            own_speed_mps: env.speed() as f64,
            conflict: self.conflict,
            intruders: env
                .intruders()
                .iter()
                .zip(&self.intruder_trails)
                .map(|(i, trail)| IntruderFrame {
                    trail: trail.clone(),
                    position: (i.position.x as f64, i.position.y as f64),
                    speed_mps: i.velocity.length() as f64,
                })
                .collect(),
            separation_m: self.separation_m,
        };
        let m = &exp.scenario.map;
        let bounds = ((m.x_m[0], m.x_m[1]), (m.y_m[0], m.y_m[1]));
        if !(64..=4096).contains(&plot_w) {
            return Err(PyValueError::new_err(format!(
                "plot_w must be within 64..=4096 pixels, got {plot_w}"
            )));
        }
        let (w, h, rgb) = frame::render(exp, &frame, bounds, plot_w)
            .map_err(|m| PyRuntimeError::new_err(format!("rendering a frame: {m}")))?;
        Ok((h, w, pyo3::types::PyBytes::new(py, &rgb)))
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
            exp: self.exp.clone(),
            own_trail: self.own_trail.clone(),
            intruder_trails: self.intruder_trails.clone(),
            conflict: self.conflict,
            separation_m: self.separation_m,
        }
    }
}
