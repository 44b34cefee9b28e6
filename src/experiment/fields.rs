//! The field table of the experiment file: each layer's fields under their tables. The
//! validation of every experiment and the generated reference both read [`SECTIONS`].

use crate::agents;
use crate::fields::Section;
use crate::sim::scenario;

/// The TOML form of a `Default`.
fn toml_of<T: serde::Serialize>(v: T) -> toml::Value {
    toml::Value::try_from(v).expect("defaults serialise")
}

/// `[algorithm.ppo]`'s defaults, with the one a resolved file leaves out when it is the
/// default (`intruder_slots`, `intruder_features`, so that files written before it stay as they were).
fn ppo_defaults() -> toml::Value {
    let mut v = toml_of(agents::ppo::PpoConfig::default());
    if let toml::Value::Table(t) = &mut v {
        t.insert(
            "intruder_slots".into(),
            toml_of(agents::ppo::slots::IntruderSlots::default()),
        );
        t.insert(
            "intruder_features".into(),
            toml_of(agents::ppo::closest_approach::IntruderFeatures::default()),
        );
    }
    v
}

/// `[algorithm]`'s own field (`kind`; each sub-table has its own defaults).
fn algorithm_defaults() -> toml::Value {
    let mut t = toml::Table::new();
    t.insert("kind".into(), toml_of(agents::AlgorithmKind::default()));
    toml::Value::Table(t)
}

/// The scenario tables that have defaults (the others a file must give).
fn scenario_defaults() -> toml::Value {
    let mut t = toml::Table::new();
    t.insert("dynamics".into(), toml_of(scenario::Dynamics::default()));
    t.insert("spawn".into(), toml_of(scenario::Spawn::default()));
    t.insert(
        "uncertainty".into(),
        toml_of(scenario::Uncertainty::default()),
    );
    t.insert("obstacles".into(), toml::Value::Array(Vec::new()));
    t.insert("intruders".into(), toml::Value::Array(Vec::new()));
    toml::Value::Table(t)
}

/// Every table of the experiment file with its fields, in file order.
pub const SECTIONS: &[Section] = &[
    Section {
        prefix: "",
        about: "the scenario: the world, its dynamics, safety, reward, episode cap and test protocol",
        fields: scenario::FIELDS,
        defaults: Some(scenario_defaults),
    },
    Section {
        prefix: "algorithm",
        about: "which algorithm trains",
        fields: agents::algorithm::FIELDS,
        defaults: Some(algorithm_defaults),
    },
    Section {
        prefix: "algorithm.ppo",
        about: "PPO's hyper-parameters (defaults: OpenAI Baselines' ppo2 MuJoCo settings)",
        fields: agents::ppo::config::FIELDS,
        defaults: Some(ppo_defaults),
    },
    Section {
        prefix: "algorithm.sac",
        about: "SAC's hyper-parameters (defaults: Stable-Baselines3's SAC)",
        fields: agents::sac::config::FIELDS,
        defaults: Some(|| toml_of(agents::sac::SacConfig::default())),
    },
    Section {
        prefix: "algorithm.ppo_lagrangian",
        about: "PPO-Lagrangian's own fields (defaults: OmniSafe's PPOLag; the cost limit the workbench's)",
        fields: agents::ppo::lagrangian::FIELDS,
        defaults: Some(|| toml_of(agents::ppo::lagrangian::LagrangianConfig::default())),
    },
    Section {
        prefix: "algorithm.ppo_lagrangian",
        about: "any field of [algorithm.ppo], overriding the file's PPO schedule for PPO-Lagrangian (absent: [algorithm.ppo]'s value)",
        fields: agents::ppo::config::FIELDS,
        defaults: None,
    },
    Section {
        prefix: "algorithm.mappo",
        about: "MAPPO's own field (multi-agent scenarios only; default: the agent-specific global state, Yu et al.'s)",
        fields: agents::ppo::mappo::FIELDS,
        defaults: Some(|| toml_of(agents::ppo::mappo::MappoConfig::default())),
    },
    Section {
        prefix: "algorithm.mappo",
        about: "any field of [algorithm.ppo], overriding the file's PPO schedule for MAPPO (absent: [algorithm.ppo]'s value)",
        fields: agents::ppo::config::FIELDS,
        defaults: None,
    },
    Section {
        prefix: "network",
        about: "the networks' shapes (absent: the algorithm's default)",
        fields: agents::network::FIELDS,
        // Absent: the algorithm's own (PPO's 2×64 tanh), not one table's default.
        defaults: None,
    },
    Section {
        prefix: "run",
        about: "run control: budget, threads, checkpoints, validation",
        fields: super::run::FIELDS,
        defaults: Some(|| toml_of(super::RunConfig::default())),
    },
    Section {
        prefix: "baselines.velocity_obstacle",
        about: "tuning of the velocity-obstacle baseline",
        fields: agents::VELOCITY_OBSTACLE_FIELDS,
        defaults: Some(|| toml_of(agents::VelocityObstacleConfig::default())),
    },
    Section {
        prefix: "baselines.orca",
        about: "tuning of the ORCA baseline",
        fields: agents::ORCA_FIELDS,
        defaults: Some(|| toml_of(agents::OrcaConfig::default())),
    },
];
