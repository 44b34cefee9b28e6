//! The one list of figures: the paper's (by experiment), and the generic set every other
//! experiment gets. Adding a figure: one entry in [`PAPER`] (or in [`generic`]) and, for a
//! new kind, its drawer in `figures/mod.rs`.

use crate::experiment::Experiment;
use crate::sim::scenario::Uncertainty;

/// What a figure draws, with its parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Kind {
    /// The airspace: obstacles, their separation rings, goal.
    EnvMap,
    /// Episode reward mean of the training runs: mean and min–max band over seeds.
    RewardCurves,
    /// The intruder reward term against distance, for this experiment's coefficients and
    /// those of `other` (paper Fig. 6).
    RewardTerm {
        /// The experiment whose coefficients are drawn beside.
        other: &'static str,
    },
    /// The protocol's test trajectories as heading arrows every `every` steps.
    HeadingField {
        /// Steps between arrows.
        every: usize,
    },
    /// The protocol's first scenario: circles (radius = speed) every `every` steps, time
    /// labels every `label_every`.
    Demo {
        /// Steps between circles.
        every: usize,
        /// Steps between time labels.
        label_every: usize,
    },
    /// Per-episode minimum distance against the experiment's yardstick ([`yardstick_m`]).
    MinDistance,
    /// An animated GIF of the protocol's first scenario.
    Animation,
    /// A multi-agent scenario's first test episode: every aircraft's track in its colour,
    /// rings of half the separation every `every` steps.
    MultiEpisode {
        /// Steps between rings.
        every: usize,
    },
    /// A multi-agent protocol's closest approach per aircraft pair and episode against the
    /// separation standard.
    PairSeparation,
    /// Every failed test episode of every seed run's final policy, flown again from the
    /// indices its `eval_summary.json` records: where and how the runs fall short.
    Failures,
    /// The algorithm study: the test protocol's success against environment steps and
    /// against training seconds (`--test-curve` logs), and the conflict steps met in
    /// training, mean and min–max over seeds per algorithm.
    Algorithms,
}

impl Kind {
    /// File extension of the output.
    pub fn extension(&self) -> &'static str {
        match self {
            Kind::Animation => "gif",
            _ => "png",
        }
    }
}

/// One figure to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// File stem.
    pub stem: String,
    /// The experiment it shows.
    pub experiment: String,
    /// What it draws.
    pub kind: Kind,
}

/// The paper's figures: (file stem, experiment, kind).
pub const PAPER: &[(&str, &str, Kind)] = &[
    ("fig01a_env_circle", "static_circle", Kind::EnvMap),
    ("fig02a_reward_circle", "static_circle", Kind::RewardCurves),
    (
        "fig03_heading_circle",
        "static_circle",
        Kind::HeadingField { every: 15 },
    ),
    ("fig01b_env_rect", "static_rect", Kind::EnvMap),
    ("fig02b_reward_rect", "static_rect", Kind::RewardCurves),
    (
        "fig04_heading_rect",
        "static_rect",
        Kind::HeadingField { every: 15 },
    ),
    (
        "fig02c_reward_noisy",
        "static_circle_noisy_position",
        Kind::RewardCurves,
    ),
    (
        "fig05a_heading_noisy",
        "static_circle_noisy_position",
        Kind::HeadingField { every: 15 },
    ),
    (
        "fig12a_min_distance_noisy",
        "static_circle_noisy_position",
        Kind::MinDistance,
    ),
    (
        "fig02d_reward_inflated",
        "static_circle_inflated",
        Kind::RewardCurves,
    ),
    (
        "fig05b_heading_inflated",
        "static_circle_inflated",
        Kind::HeadingField { every: 15 },
    ),
    (
        "fig12b_min_distance_inflated",
        "static_circle_inflated",
        Kind::MinDistance,
    ),
    (
        "fig06_reward_term",
        "moving_stochastic",
        Kind::RewardTerm {
            other: "moving_deterministic",
        },
    ),
    (
        "fig07a_reward_stochastic",
        "moving_stochastic",
        Kind::RewardCurves,
    ),
    (
        "fig08_demo_stochastic",
        "moving_stochastic",
        Kind::Demo {
            every: 5,
            label_every: 10,
        },
    ),
    (
        "fig09_min_distance_stochastic",
        "moving_stochastic",
        Kind::MinDistance,
    ),
    (
        "fig07b_reward_deterministic",
        "moving_deterministic",
        Kind::RewardCurves,
    ),
    (
        "fig10_demo_deterministic",
        "moving_deterministic",
        Kind::Demo {
            every: 3,
            label_every: 6,
        },
    ),
    (
        "fig11_min_distance_deterministic",
        "moving_deterministic",
        Kind::MinDistance,
    ),
];

/// The experiments the paper has figures of, in order.
pub fn paper_experiments() -> Vec<&'static str> {
    let mut names: Vec<&str> = Vec::new();
    for (_, e, _) in PAPER {
        if !names.contains(e) {
            names.push(e);
        }
    }
    names
}

/// The distance a figure of minimum distances is judged against: the separation standard,
/// or for a static case with position noise the noise radius (paper Fig. 12: 75 m).
pub fn yardstick_m(exp: &Experiment) -> f64 {
    let noise = match exp.scenario.uncertainty {
        Uncertainty::PositionRing { radius_m, .. } if exp.scenario.intruders.is_empty() => radius_m,
        _ => 0.0,
    };
    exp.scenario.safety.separation_m.max(noise)
}

/// The generic figures of an experiment without paper figures: its map, reward curves,
/// test trajectories (heading field for static cases, the first scenario for intruder
/// cases), minimum distances where there is a yardstick.
pub fn generic(exp: &Experiment) -> Vec<(String, Kind)> {
    let n = &exp.scenario.name;
    let mut out = vec![
        (format!("{n}_env"), Kind::EnvMap),
        (format!("{n}_reward"), Kind::RewardCurves),
    ];
    if exp.scenario.is_multi() {
        out.push((format!("{n}_episode"), Kind::MultiEpisode { every: 10 }));
        out.push((format!("{n}_pair_separation"), Kind::PairSeparation));
        return out;
    }
    if exp.scenario.intruders.is_empty() {
        out.push((format!("{n}_heading"), Kind::HeadingField { every: 15 }));
    } else {
        out.push((
            format!("{n}_demo"),
            Kind::Demo {
                every: 5,
                label_every: 10,
            },
        ));
    }
    if yardstick_m(exp) > 0.0 {
        out.push((format!("{n}_min_distance"), Kind::MinDistance));
    }
    out
}

/// Every figure of `exp`: the paper's if it has any, else the generic set; plus (one
/// ownship) the animation `anim_<experiment>`, the failed test episodes
/// `failures_<experiment>` and,
/// where runs of more than one algorithm are given (`algorithms`: how many), the algorithm
/// study `algorithms_<experiment>`.
pub fn figures_of(exp: &Experiment, algorithms: usize) -> Vec<Figure> {
    let paper: Vec<(String, Kind)> = PAPER
        .iter()
        .filter(|(_, e, _)| *e == exp.scenario.name)
        .map(|(s, _, k)| (s.to_string(), *k))
        .collect();
    let mut list = if paper.is_empty() {
        generic(exp)
    } else {
        paper
    };
    // The animation and the failure map fly one ownship: not drawn for several aircraft.
    if !exp.scenario.is_multi() {
        list.push((format!("anim_{}", exp.scenario.name), Kind::Animation));
        list.push((format!("failures_{}", exp.scenario.name), Kind::Failures));
    }
    if algorithms > 1 {
        list.push((
            format!("algorithms_{}", exp.scenario.name),
            Kind::Algorithms,
        ));
    }
    list.into_iter()
        .map(|(stem, kind)| Figure {
            stem,
            experiment: exp.scenario.name.clone(),
            kind,
        })
        .collect()
}
