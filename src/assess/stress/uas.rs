//! The workbench's environment as a stress-test [`Simulator`]: one encounter (a seeded
//! episode of an assessment's encounter distribution), a policy acting with its mean
//! action, the disturbance draws chosen by the search, the miss distance the closest
//! approach beyond the NMAC radius. [`PairSim`] flies two policies through the same draws
//! for differential stress testing: its failure is "A has an NMAC and B does not".
//!
//! The policies are taken to act on the state alone (mean actions: PPO's, SAC's and the
//! planners' are): a search resumes an episode from a copy of the environment, not of the
//! policy.

use crate::agents::Policy;
use crate::assess::stress::{Simulator, log_phi};
use crate::protocol::EpisodeSpec;
use crate::sim::scenario::{ActionMode, Scenario};
use crate::sim::{Env, MadeEnv, make_env};

/// One policy on one encounter.
pub struct UasSim<'a> {
    scenario: std::sync::Arc<Scenario>,
    policy: &'a mut dyn Policy,
    spec: EpisodeSpec,
    nmac_m: f64,
    log_sigma_per_step: f64,
    per_step: usize,
    reset: Option<ResetDraws>,
}

/// The reset draws a search may choose ([`UasSim::searching_resets`]): the start where the
/// scenario draws it uniformly from a box (x, then y), then every intruder's heading
/// (uniform in its range). The intruders' origins stay the encounter's: they are drawn
/// under the spawn rule by rejection, a density the search does not model.
#[derive(Debug, Clone, PartialEq)]
pub struct ResetDraws {
    start_box: Option<([f64; 2], [f64; 2])>,
    headings: usize,
    /// `−Σ ln width` over the non-degenerate ranges (m for the box, rad for headings).
    log_density: f64,
}

impl ResetDraws {
    /// The reset draws of `scenario`'s encounter `spec` (`None`: it has none).
    pub fn of(scenario: &Scenario, spec: &EpisodeSpec) -> Option<Self> {
        let start_box = match scenario.start {
            crate::sim::scenario::Start::Box { x_m, y_m } if spec.start.is_none() => {
                Some((x_m, y_m))
            }
            _ => None,
        };
        let headings = scenario.intruders.len();
        if start_box.is_none() && headings == 0 {
            return None;
        }
        let ln_w = |r: [f64; 2]| {
            if r[1] > r[0] {
                -(r[1] - r[0]).ln()
            } else {
                0.0
            }
        };
        let mut log_density = start_box.map_or(0.0, |(x, y)| ln_w(x) + ln_w(y));
        for i in &scenario.intruders {
            log_density += ln_w([i.heading_deg[0].to_radians(), i.heading_deg[1].to_radians()]);
        }
        Some(ResetDraws {
            start_box,
            headings,
            log_density,
        })
    }

    /// Standard normals a reset takes.
    pub fn len(&self) -> usize {
        2 * usize::from(self.start_box.is_some()) + self.headings
    }

    /// Whether it takes none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Sets `env`'s next reset's headings from the draws `z`, each through Φ to a quantile
    /// of its range, and returns the start they give (`None`: the start is not drawn).
    pub fn apply(&self, z: &[f64], env: &mut MadeEnv) -> Option<[f64; 2]> {
        // Φ(z) = erfc(−z/√2)/2.
        let u: Vec<f64> = z
            .iter()
            .map(|&z| 0.5 * libm::erfc(-z / std::f64::consts::SQRT_2))
            .collect();
        let p = |r: [f64; 2], u: f64| r[0] + (r[1] - r[0]) * u;
        let start = self.start_box.map(|(x, y)| [p(x, u[0]), p(y, u[1])]);
        env.unwrapped_mut()
            .force_headings(&u[2 * usize::from(start.is_some())..]);
        start
    }
}

/// The state a search keeps: the environment and its last observation.
#[derive(Clone)]
pub struct UasState {
    env: MadeEnv,
    obs: Vec<f32>,
    action: Vec<f32>,
}

impl UasState {
    /// The environment.
    pub fn env(&self) -> &MadeEnv {
        &self.env
    }
}

impl<'a> UasSim<'a> {
    /// `policy` on encounter `spec` of `scenario` (whose `[disturbance]` must draw).
    pub fn new(
        scenario: std::sync::Arc<Scenario>,
        policy: &'a mut dyn Policy,
        spec: EpisodeSpec,
    ) -> Self {
        let d = scenario.disturbance;
        let k = scenario.intruders.len() as f64;
        let mut log_sigma = 0.0;
        if d.ownship_position_sd_m > 0.0 {
            log_sigma += 2.0 * d.ownship_position_sd_m.ln();
        }
        if d.intruder_heading_sd_deg > 0.0 {
            log_sigma += k * d.intruder_heading_sd_deg.to_radians().ln();
        }
        if d.intruder_speed_sd_mps > 0.0 {
            log_sigma += k * d.intruder_speed_sd_mps.ln();
        }
        let env = make_env(&scenario, spec.seed);
        UasSim {
            nmac_m: scenario.safety.nmac_m(),
            per_step: env.unwrapped().draws_per_step(),
            log_sigma_per_step: log_sigma,
            scenario,
            policy,
            spec,
            reset: None,
        }
    }

    /// With `on`, searches the encounter's reset draws too ([`ResetDraws`]); without them
    /// the encounter starts as its seed draws it.
    pub fn searching_resets(mut self, on: bool) -> Self {
        self.reset = ResetDraws::of(&self.scenario, &self.spec).filter(|_| on);
        self
    }

    /// `miss` of a closest approach `d`: beyond the NMAC radius (≤ 0: inside it; at 0 m
    /// radius, touching counts).
    fn miss_of(&self, d: f64) -> f64 {
        if self.nmac_m > 0.0 {
            d - self.nmac_m
        } else {
            d
        }
    }
}

impl Simulator for UasSim<'_> {
    type State = UasState;

    fn draws_per_step(&self) -> usize {
        self.per_step
    }

    fn reset_draws(&self) -> usize {
        self.reset.as_ref().map_or(0, ResetDraws::len)
    }

    fn reset_log_density(&self, _reset: &[f64]) -> f64 {
        self.reset.as_ref().map_or(0.0, |r| r.log_density)
    }

    fn start(&mut self, reset: &[f64]) -> UasState {
        let mut env = make_env(&self.scenario, self.spec.seed);
        let mut obs = vec![0.0; env.observation_dim()];
        let action = vec![0.0; env.action_dim()];
        let start = match &self.reset {
            Some(r) => r.apply(reset, &mut env).or(self.spec.start),
            None => self.spec.start,
        };
        env.unwrapped_mut()
            .set_next_start(start.map(|p| rapier2d::math::Vector::new(p[0] as f32, p[1] as f32)));
        env.reset(Some(self.spec.seed), &mut obs);
        self.policy.begin_episode(self.spec.seed, ActionMode::Mean);
        UasState { env, obs, action }
    }

    fn step(&mut self, s: &mut UasState, z: &[f64]) -> bool {
        s.env.unwrapped_mut().force_draws(z);
        self.policy.act(s.env.unwrapped(), &s.obs, &mut s.action);
        s.env.step(&s.action, &mut s.obs).done()
    }

    fn miss(&self, s: &UasState) -> f64 {
        self.miss_of(s.env.unwrapped().info().min_separation_m as f64)
    }

    fn log_density(&self, z: &[f64]) -> f64 {
        log_phi(z) - self.log_sigma_per_step
    }
}

/// Two policies through the same draws of one encounter.
pub struct PairSim<'a, 'b> {
    /// The policy that is to fail.
    pub a: UasSim<'a>,
    /// The policy that is to fly clean.
    pub b: UasSim<'b>,
}

/// Both flights' states and whether each has ended.
#[derive(Clone)]
pub struct PairState {
    /// A's flight.
    pub a: UasState,
    /// B's flight.
    pub b: UasState,
    a_done: bool,
    b_done: bool,
}

/// What B failing adds to the pair's miss distance: far from the event searched for.
const B_FAILED: f64 = 1000.0;

impl Simulator for PairSim<'_, '_> {
    type State = PairState;

    fn draws_per_step(&self) -> usize {
        self.a.per_step
    }

    fn reset_draws(&self) -> usize {
        self.a.reset_draws()
    }

    fn reset_log_density(&self, reset: &[f64]) -> f64 {
        self.a.reset_log_density(reset)
    }

    fn start(&mut self, reset: &[f64]) -> PairState {
        PairState {
            a: self.a.start(reset),
            b: self.b.start(reset),
            a_done: false,
            b_done: false,
        }
    }

    fn step(&mut self, s: &mut PairState, z: &[f64]) -> bool {
        if !s.a_done {
            s.a_done = self.a.step(&mut s.a, z);
        }
        if !s.b_done {
            s.b_done = self.b.step(&mut s.b, z);
        }
        s.a_done && s.b_done
    }

    /// A's miss distance; B's NMAC adds [`B_FAILED`] (and B's margin counts against the
    /// pair while it is below A's).
    fn miss(&self, s: &PairState) -> f64 {
        let (ma, mb) = (self.a.miss(&s.a), self.b.miss(&s.b));
        if mb <= 0.0 {
            B_FAILED + ma.max(0.0) - mb
        } else {
            ma
        }
    }

    fn log_density(&self, z: &[f64]) -> f64 {
        self.a.log_density(z)
    }
}
