//! The paper's reward functions, eq. (13) for static obstacles and eq. (14) for intruders,
//! as one formula with the coefficients of the experiment file's `[reward]` table.

use crate::sim::scenario::Reward;

/// The outcome of one step that the reward depends on (the state *after* the step).
#[derive(Debug, Clone, Copy)]
pub struct RewardInput<'a> {
    /// Distance from the ownship to the goal, metres.
    pub goal_distance_m: f64,
    /// Distance from the ownship to each intruder, metres.
    pub intruder_distances_m: &'a [f64],
    /// The ownship is closer than the paid conflict radius to an obstacle or intruder
    /// ([`Reward::paid_radius_m`]: the separation, unless `reward.conflict_radius_m` widens it).
    pub conflict: bool,
    /// The ownship is inside the goal region.
    pub goal: bool,
    /// The step's heading change |Δψ| (degrees).
    pub turn_deg: f64,
    /// The step's speed change |Δv| (m/s).
    pub speed_change_mps: f64,
}

impl Reward {
    /// Paper §3.4, eqs. (13) and (14):
    ///
    /// ```text
    /// R = goal                                                       on the goal state
    /// R = −c_g·d_g − c_0 + Σ_i c_1·(atan(c_2·(d_i − c_3)) − π/2) − conflict   on a conflict
    /// R = −c_g·d_g − c_0 + Σ_i c_1·(atan(c_2·(d_i − c_3)) − π/2)              otherwise
    /// ```
    ///
    /// all times `scale`, with d_g and d_i in the paper's pixel (`length_unit_m` = 10 m).
    /// Eq. (13) is the case c_1 = 0 (no intruders), goal = 10, conflict = 16.
    /// A step that is both a conflict and inside the goal region is paid as a conflict: a
    /// conflict is never rewarded as an arrival (the paper does not say; safety first).
    ///
    /// Every step, the goal state's included, also pays the smoothness penalty the paper
    /// names as future work ("a penalty of large heading or speed change due to the power
    /// consumption", §3.4): `− scale·(c_turn·|Δψ| + c_speed·|Δv|)`, Δψ in degrees, Δv in
    /// m/s. Both coefficients are 0 in the paper's cases (the term is then not computed).
    pub fn step(&self, x: RewardInput<'_>) -> f64 {
        let r = self.state_term(&x);
        if self.c_turn == 0.0 && self.c_speed == 0.0 {
            return r;
        }
        r - self.scale * (self.c_turn * x.turn_deg + self.c_speed * x.speed_change_mps)
    }

    /// Eqs. (13)/(14) without the smoothness penalty.
    fn state_term(&self, x: &RewardInput<'_>) -> f64 {
        if x.goal && !x.conflict {
            return self.scale * self.goal;
        }
        let px = |metres: f64| metres / self.length_unit_m;
        let mut r = -self.c_g * px(x.goal_distance_m) - self.c_0;
        if self.c_1 != 0.0 {
            r += x
                .intruder_distances_m
                .iter()
                .map(|&d| self.proximity_term(d))
                .sum::<f64>();
        }
        if x.conflict {
            r -= self.conflict;
        }
        self.scale * r
    }

    /// The distance (m) within which a step pays `conflict`: `conflict_radius_m`, absent the
    /// separation standard `separation_m` (the paper's, which counts and pays the same
    /// conflicts). With 0 the paid conflict is touching or entering, as the standard's.
    pub fn paid_radius_m(&self, separation_m: f64) -> f64 {
        self.conflict_radius_m.unwrap_or(separation_m)
    }

    /// The intruder-distance term of eq. (14), c_1·(atan(c_2·(d − c_3)) − π/2) with d in px,
    /// before `scale` (paper Fig. 6 plots it for the stochastic coefficients).
    pub fn proximity_term(&self, distance_m: f64) -> f64 {
        let d = distance_m / self.length_unit_m;
        self.c_1 * ((self.c_2 * (d - self.c_3)).atan() - std::f64::consts::FRAC_PI_2)
    }
}
