//! MAPPO (Yu et al. 2022, "The Surprising Effectiveness of PPO in Cooperative Multi-Agent
//! Games"): PPO with one policy shared by every learning aircraft — each reads only its own
//! observation, as in the shared-policy PPO — and a *centralised* critic that also reads the
//! episode's global state ([`crate::sim::MultiEnv::global_state`]: every aircraft's position,
//! velocity, goal and whether it flies, and every scripted intruder's position and velocity).
//! The critic is used only in training (advantages and value targets); the deployed policy is
//! the actor alone, so a MAPPO checkpoint flies like any PPO one.
//!
//! The update is PPO's (`update.rs`): the critic's input is its own buffer, and the
//! hand-derived gradient differentiates the critic on it (the fast path covers MAPPO's
//! networks of the standard shape; any other shape trains through burn's autodiff on the same
//! loss). `[algorithm.mappo]` holds the field below and any field of `[algorithm.ppo]`, which
//! it overrides.

use serde::{Deserialize, Serialize};

use crate::agents::ppo::config::PpoConfig;
use crate::fields::{Field, Limit, Violation};

/// What MAPPO's critic reads.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CriticInput {
    /// The agent's own (normalised) observation, then the global state: Yu et al.'s
    /// "agent-specific global state" (their recommendation).
    #[default]
    AgentSpecific,
    /// The global state alone (Yu et al.'s "environment-provided" state): one value per
    /// episode, the same for every agent of it.
    Global,
}

/// MAPPO's own hyper-parameters, and the PPO fields it overrides.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(default)]
pub struct MappoConfig {
    /// What the centralised critic reads (default: the agent-specific global state).
    pub critic_input: CriticInput,
    /// Fields of `[algorithm.ppo]` overridden for this algorithm.
    #[serde(flatten)]
    pub ppo: toml::Table,
}

impl MappoConfig {
    /// PPO's schedule for MAPPO: `base` (the file's `[algorithm.ppo]`) with this table's PPO
    /// fields over it.
    pub fn schedule(&self, base: &PpoConfig) -> Result<PpoConfig, Violation> {
        base.overridden(&self.ppo)
    }
}

impl CriticInput {
    /// Width of the critic's input for an observation of `obs_dim` and a global state of
    /// `state_dim` values.
    pub fn width(self, obs_dim: usize, state_dim: usize) -> usize {
        match self {
            CriticInput::AgentSpecific => obs_dim + state_dim,
            CriticInput::Global => state_dim,
        }
    }

    /// Appends one critic input row: the (normalised) observation `obs` then `state`, or
    /// `state` alone.
    pub fn push_row(self, obs: &[f32], state: &[f32], out: &mut Vec<f32>) {
        if self == CriticInput::AgentSpecific {
            out.extend_from_slice(obs);
        }
        out.extend_from_slice(state);
    }
}

const fn f(path: &'static str, unit: &'static str, limit: Limit, doc: &'static str) -> Field {
    Field::new(path, unit, limit, doc)
}

/// `[algorithm.mappo]`'s own fields (any field of `[algorithm.ppo]` may be given here too,
/// overriding it).
pub const FIELDS: &[Field] = &[f(
    "critic_input",
    "-",
    Limit::Choice(&["agent_specific", "global"]),
    "what the centralised critic reads: the agent's observation then the global state (agent_specific, Yu et al.'s recommendation), or the global state alone (global)",
)];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn critic_rows_are_the_observation_then_the_state_or_the_state_alone() {
        let (obs, state) = ([1.0f32, 2.0], [3.0f32, 4.0, 5.0]);
        let mut out = Vec::new();
        CriticInput::AgentSpecific.push_row(&obs, &state, &mut out);
        assert_eq!(out, [1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(CriticInput::AgentSpecific.width(2, 3), 5);
        out.clear();
        CriticInput::Global.push_row(&obs, &state, &mut out);
        assert_eq!(out, [3.0, 4.0, 5.0]);
        assert_eq!(CriticInput::Global.width(2, 3), 3);
    }

    #[test]
    fn the_ppo_fields_it_overrides_are_checked_by_name() {
        let mut t = toml::Table::new();
        t.insert("num_steps".into(), toml::Value::Integer(64));
        let s = MappoConfig {
            ppo: t.clone(),
            ..MappoConfig::default()
        }
        .schedule(&PpoConfig::default())
        .unwrap();
        assert_eq!(s.num_steps, 64);
        t.insert("num_stepz".into(), toml::Value::Integer(64));
        let err = MappoConfig {
            ppo: t,
            ..MappoConfig::default()
        }
        .schedule(&PpoConfig::default())
        .unwrap_err();
        assert_eq!(err.field, "num_stepz", "{err:?}");
    }
}
