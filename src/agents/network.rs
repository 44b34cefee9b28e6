//! The `[network]` table: hidden layer sizes and activation of the actor and the critic.
//! One `hidden` / `activation` pair sets both networks; `[network.actor]` and
//! `[network.critic]` set one each. What a file leaves out is the algorithm's own default
//! (PPO: the paper's 2×64 tanh), resolved by [`NetworkConfig::resolve`].

use serde::{Deserialize, Serialize};

use crate::fields::{Field, Limit};

/// The nonlinearity after each hidden layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// tanh (the paper's and Baselines' choice).
    Tanh,
    /// max(0, x) (SB3's default for off-policy algorithms).
    Relu,
}

impl Activation {
    /// Every activation, as the file names it.
    pub const NAMES: &'static [&'static str] = &["tanh", "relu"];
}

/// One multilayer perceptron's shape: hidden widths in order, one activation for all.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MlpSpec {
    /// Widths of the hidden layers, input side first.
    pub hidden: Vec<usize>,
    /// The nonlinearity after each hidden layer.
    pub activation: Activation,
}

impl MlpSpec {
    /// `layers` hidden layers of `width` units with `activation`.
    pub fn uniform(layers: usize, width: usize, activation: Activation) -> MlpSpec {
        MlpSpec {
            hidden: vec![width; layers],
            activation,
        }
    }
}

/// A network table as the file gives it: every entry optional.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartialMlp {
    /// Hidden widths.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hidden: Option<Vec<usize>>,
    /// Activation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub activation: Option<Activation>,
}

/// The `[network]` table as the file gives it.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkConfig {
    /// Hidden widths of both networks (each network's own table wins).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hidden: Option<Vec<usize>>,
    /// Activation of both networks (each network's own table wins).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub activation: Option<Activation>,
    /// `[network.actor]`: the policy network.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actor: Option<PartialMlp>,
    /// `[network.critic]`: the value network(s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic: Option<PartialMlp>,
}

/// The resolved shapes of an algorithm's networks.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Networks {
    /// The policy network.
    pub actor: MlpSpec,
    /// The value network (each of them, for algorithms with several).
    pub critic: MlpSpec,
}

impl NetworkConfig {
    /// Each network's shape: its own table's entries, else the shared ones, else `default`
    /// (the algorithm's).
    pub fn resolve(&self, default: &Networks) -> Networks {
        let one = |own: &Option<PartialMlp>, fallback: &MlpSpec| {
            let own = own.clone().unwrap_or_default();
            MlpSpec {
                hidden: own
                    .hidden
                    .or_else(|| self.hidden.clone())
                    .unwrap_or_else(|| fallback.hidden.clone()),
                activation: own
                    .activation
                    .or(self.activation)
                    .unwrap_or(fallback.activation),
            }
        };
        Networks {
            actor: one(&self.actor, &default.actor),
            critic: one(&self.critic, &default.critic),
        }
    }
}

impl Networks {
    /// The file form of these shapes: one shared pair when both networks agree.
    pub fn to_config(&self) -> NetworkConfig {
        if self.actor == self.critic {
            NetworkConfig {
                hidden: Some(self.actor.hidden.clone()),
                activation: Some(self.actor.activation),
                actor: None,
                critic: None,
            }
        } else {
            let part = |m: &MlpSpec| PartialMlp {
                hidden: Some(m.hidden.clone()),
                activation: Some(m.activation),
            };
            NetworkConfig {
                hidden: None,
                activation: None,
                actor: Some(part(&self.actor)),
                critic: Some(part(&self.critic)),
            }
        }
    }
}

/// Most hidden layers of one network.
pub const MAX_LAYERS: usize = 16;
/// Widest hidden layer.
pub const MAX_WIDTH: i64 = 4096;

const HIDDEN: Limit = Limit::Ints {
    max_len: MAX_LAYERS,
    min: 1,
    max: MAX_WIDTH,
};
const ACTIVATION: Limit = Limit::Choice(Activation::NAMES);

/// `[network]`'s fields.
pub const FIELDS: &[Field] = &[
    Field::new(
        "hidden",
        "units",
        HIDDEN,
        "hidden layer widths of both networks, input side first (absent: the algorithm's default)",
    ),
    Field::new(
        "activation",
        "-",
        ACTIVATION,
        "nonlinearity of both networks' hidden layers: tanh | relu",
    ),
    Field::new(
        "actor.hidden",
        "units",
        HIDDEN,
        "the policy network's hidden widths (wins over `hidden`)",
    ),
    Field::new(
        "actor.activation",
        "-",
        ACTIVATION,
        "the policy network's activation (wins over `activation`)",
    ),
    Field::new(
        "critic.hidden",
        "units",
        HIDDEN,
        "the value network's hidden widths (wins over `hidden`)",
    ),
    Field::new(
        "critic.activation",
        "-",
        ACTIVATION,
        "the value network's activation (wins over `activation`)",
    ),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn own_tables_win_over_shared_entries_which_win_over_the_default() {
        let default = Networks {
            actor: MlpSpec::uniform(2, 64, Activation::Tanh),
            critic: MlpSpec::uniform(2, 64, Activation::Tanh),
        };
        assert_eq!(NetworkConfig::default().resolve(&default), default);
        let cfg = NetworkConfig {
            hidden: Some(vec![32, 32, 32]),
            activation: None,
            actor: None,
            critic: Some(PartialMlp {
                hidden: None,
                activation: Some(Activation::Relu),
            }),
        };
        let n = cfg.resolve(&default);
        assert_eq!(n.actor, MlpSpec::uniform(3, 32, Activation::Tanh));
        assert_eq!(n.critic, MlpSpec::uniform(3, 32, Activation::Relu));
        assert_eq!(n.to_config().resolve(&default), n);
        assert_eq!(default.to_config().resolve(&n), default);
    }
}
