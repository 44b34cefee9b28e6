//! The field table of the experiment file: each layer's fields under their tables. The
//! validation of every experiment and the generated reference both read [`SECTIONS`].

use crate::agents;
use crate::fields::Section;
use crate::sim::scenario;

/// Every table of the experiment file with its fields, in file order.
pub const SECTIONS: &[Section] = &[
    Section {
        prefix: "",
        about: "the scenario: the world, its dynamics, safety, reward, episode cap and test protocol",
        fields: scenario::FIELDS,
    },
    Section {
        prefix: "algorithm",
        about: "which algorithm trains",
        fields: agents::algorithm::FIELDS,
    },
    Section {
        prefix: "algorithm.ppo",
        about: "PPO's hyper-parameters (defaults: OpenAI Baselines' ppo2 MuJoCo settings)",
        fields: agents::ppo::config::FIELDS,
    },
    Section {
        prefix: "network",
        about: "the networks' shapes (absent: the algorithm's default)",
        fields: agents::network::FIELDS,
    },
    Section {
        prefix: "run",
        about: "run control: budget, threads, checkpoints, validation",
        fields: super::run::FIELDS,
    },
    Section {
        prefix: "baselines.velocity_obstacle",
        about: "tuning of the velocity-obstacle baseline",
        fields: agents::VELOCITY_OBSTACLE_FIELDS,
    },
];
