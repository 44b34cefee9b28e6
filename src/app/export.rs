//! `workbench export <run> --out DIR`: a trained policy in open formats, for PyTorch, numpy
//! or any other runtime — the weights as safetensors, everything else as JSON.
//!
//! | file | what |
//! | --- | --- |
//! | `policy.safetensors` | float32 tensors named as a PyTorch `nn.Sequential(Linear, act, …, Linear)` state dict — for the paper's 2×64 tanh `actor.{0,2,4}.{weight,bias}`, `critic.{0,2,4}.{weight,bias}`; a deeper network has more even indices — (weights `[out, in]`, `y = x @ W.T + b`), and `log_std` `[act_dim]` |
//! | `policy.json` | format and version, the experiment, the source checkpoint and its step, the observation normaliser (mean, var, ε, clip, formula), the layer layout, the observation's components, the action's scale |
//!
//! The deterministic action is `actor(normalise(obs))`, clipped to [-1, 1] by the
//! environment; `policy.json` spells out each step. `python/uas_workbench/exported.py` is a
//! numpy loader that reproduces the Rust policy's actions from these two files (tested).

use std::borrow::Cow;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

use burn::prelude::Device;
use safetensors::{Dtype, View};
use serde::Serialize;
use serde_json::json;

use crate::agents::network::Activation;
use crate::agents::nn::plain::PlainMlp;
use crate::agents::ppo::checkpoint;
use crate::agents::ppo::slots::SlotLayout;
use crate::app::output::atomic_write;
use crate::app::run_dir::RunDir;
use crate::error::{Error, Result};
use crate::experiment::Experiment;

/// The weights file.
pub const WEIGHTS: &str = "policy.safetensors";
/// The description file.
pub const DESCRIPTION: &str = "policy.json";
/// `format` in `policy.json`.
pub const FORMAT: &str = "uas_workbench.policy";
/// `format_version` in `policy.json`; bumped when the layout changes (2: the optional
/// `intruder_sort` and `intruder_closest_approach` before the normaliser; 3: the sort's
/// optional `urgency`).
pub const FORMAT_VERSION: u32 = 3;
/// The normaliser's ε: `(x − mean) / √(var + ε)` (`agents::ppo::normalizer`).
pub const NORMALIZER_EPSILON: f64 = 1e-8;

/// `policy.json`: everything but the weights, spelled out so that any runtime can rebuild
/// the policy from the two files.
#[derive(Debug, Serialize, schemars::JsonSchema)]
pub struct PolicyDescription {
    /// Always `uas_workbench.policy`.
    pub format: &'static str,
    /// Bumped when the layout changes.
    pub format_version: u32,
    /// The algorithm that trained it (`ppo`, `sac`, `ppo_lagrangian`, `mappo`).
    pub algorithm: String,
    /// The experiment the policy was trained on.
    pub experiment: String,
    /// The checkpoint exported.
    pub source: String,
    /// Environment steps the checkpoint had trained.
    pub global_step: u64,
    /// Its training seed.
    pub seed: u64,
    /// The weights file (`policy.safetensors`), beside this one.
    pub weights: &'static str,
    /// How the tensors make the networks, in words.
    pub weight_layout: &'static str,
    /// The observation the policy reads.
    pub observation: ObservationLayout,
    /// The intruder slots' sort, applied first (absent: the slots are read as observed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub intruder_sort: Option<SortLayout>,
    /// Each slot's `Vref` replaced by its closest approach, after the sort (absent: as
    /// observed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub intruder_closest_approach: Option<ClosestApproachLayout>,
    /// The observation normaliser applied before the networks.
    pub normalizer: NormalizerLayout,
    /// The policy network.
    pub actor: NetworkLayout,
    /// The value network (SAC: the first Q network).
    pub critic: NetworkLayout,
    /// SAC's second Q network.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub critic2: Option<NetworkLayout>,
    /// PPO-Lagrangian's cost critic.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cost_critic: Option<NetworkLayout>,
    /// The Gaussian's log standard deviation.
    pub log_std: LogStd,
    /// The action the policy outputs.
    pub action: ActionLayout,
}

/// `observation` in `policy.json`.
#[derive(Debug, Serialize, schemars::JsonSchema)]
pub struct ObservationLayout {
    /// Its width.
    pub dim: usize,
    /// Each component's name in order (`d_g`, `v_x`, …, `intruder2.vref_y`: paper eqs. 5–8).
    pub components: Vec<String>,
}

/// `normalizer` in `policy.json`.
#[derive(Debug, Serialize, schemars::JsonSchema)]
pub struct NormalizerLayout {
    /// Whether observations are normalised at all.
    pub enabled: bool,
    /// Running mean per component.
    pub mean: Vec<f64>,
    /// Running variance per component.
    pub var: Vec<f64>,
    /// ε under the square root.
    pub epsilon: f64,
    /// Normalised values are clipped to ±clip.
    pub clip: f64,
    /// The formula, in words.
    pub formula: &'static str,
}

/// `intruder_sort` in `policy.json`: `algorithm.ppo.intruder_slots = "nearest_first"` or
/// `"most_urgent_first"`.
#[derive(Debug, Serialize, schemars::JsonSchema)]
pub struct SortLayout {
    /// The slots sorted.
    #[serde(flatten)]
    pub slots: SlotLayout,
    /// Index within a slot of the distance value d (the sort key without `urgency`).
    pub key: usize,
    /// The sort, in words.
    pub formula: &'static str,
    /// Sorted most urgent first (absent: nearest first).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub urgency: Option<UrgencyLayout>,
}

const SORT_FORMULA: &str = "before the normaliser: obs[start : start + width·count] as count slots of \
                            width values, reordered by each slot's value at `key` ascending \
                            (the nearest intruder first), or by the urgency's key where there \
                            is one; equal keys keep their order (a stable sort)";

/// `urgency` in `intruder_sort`: `algorithm.ppo.intruder_slots = "most_urgent_first"`.
#[derive(Debug, Serialize, schemars::JsonSchema)]
pub struct UrgencyLayout {
    /// Index within a slot of P_x (P_y follows).
    pub position: usize,
    /// Index within a slot of Vref_x (Vref_y follows).
    pub vref: usize,
    /// The separation whose loss is predicted (m).
    pub separation_m: f64,
    /// The position's scale (m).
    pub position_scale_m: f64,
    /// Vref's scale (m/s).
    pub velocity_scale_mps: f64,
    /// Losses predicted later than this (s) count as none.
    pub horizon_s: f64,
    /// The key, in words.
    pub formula: &'static str,
}

const URGENCY_FORMULA: &str = "in float64 from the float32 values: r = (obs[position], obs[position + 1]) · \
    position_scale_m, u = (obs[vref], obs[vref + 1]) · velocity_scale_mps, s = separation_m, \
    a = u·u, b = r·u, c = r·r − s·s; the time to loss of separation t = 0 when c ≤ 0, else \
    infinite when a = 0 or b ≤ 0 or b·b − a·c < 0, else c / (b + sqrt(b·b − a·c)); the key, \
    compared element by element, is (0, t, d) when t ≤ horizon_s and (1, d, 0) otherwise, \
    with d = float64(obs[key])";

/// `intruder_closest_approach` in `policy.json`: `algorithm.ppo.intruder_features =
/// "closest_approach"`.
#[derive(Debug, Serialize, schemars::JsonSchema)]
pub struct ClosestApproachLayout {
    /// The slots rewritten.
    #[serde(flatten)]
    pub slots: SlotLayout,
    /// Index within a slot of P_x (P_y follows).
    pub position: usize,
    /// Index within a slot of Vref_x (Vref_y follows): the values rewritten.
    pub vref: usize,
    /// The position's scale (m).
    pub position_scale_m: f64,
    /// Vref's scale (m/s).
    pub velocity_scale_mps: f64,
    /// The look-ahead (s).
    pub horizon_s: f64,
    /// The stage, in words.
    pub formula: &'static str,
}

const CLOSEST_APPROACH_FORMULA: &str = "after the sort, in every slot, in float64 from the float32 \
    values: r = (obs[position], obs[position + 1]) · position_scale_m, u = (obs[vref], \
    obs[vref + 1]) · velocity_scale_mps, t = clip(r·u / (u·u), 0, horizon_s) (0 when u·u = 0), \
    m = r − u·t; then obs[vref] = float32(t / horizon_s), obs[vref + 1] = \
    float32(sqrt(m·m) / position_scale_m)";

/// One network (`actor`, `critic`) in `policy.json`.
#[derive(Debug, Serialize, schemars::JsonSchema)]
pub struct NetworkLayout {
    /// Its Linear layers in order.
    pub layers: Vec<Layer>,
    /// What its output means.
    pub output: &'static str,
}

/// One Linear layer and the activation after it.
#[derive(Debug, Serialize, schemars::JsonSchema)]
pub struct Layer {
    /// Name of its weight tensor, `[out, in]`.
    pub weight: String,
    /// Name of its bias tensor, `[out]`.
    pub bias: String,
    /// Inputs.
    #[serde(rename = "in")]
    pub d_in: usize,
    /// Outputs.
    #[serde(rename = "out")]
    pub d_out: usize,
    /// `tanh`, `relu`, or `none` after the last layer.
    pub activation: &'static str,
}

/// `log_std` in `policy.json`.
#[derive(Debug, Serialize, schemars::JsonSchema)]
pub struct LogStd {
    /// The tensor's name, `[act_dim]` (absent: state-dependent, an output of the actor).
    pub tensor: Option<&'static str>,
    /// What it holds.
    pub meaning: String,
}

/// `action` in `policy.json`.
#[derive(Debug, Serialize, schemars::JsonSchema)]
pub struct ActionLayout {
    /// Its width.
    pub dim: usize,
    /// How the deterministic action follows from the actor's output: `none` (the first
    /// `dim` outputs as they are) or `tanh` (tanh of the first `dim` outputs).
    pub squash: &'static str,
    /// The environment clips each component to this range.
    pub clip: [f64; 2],
    /// Each component in order.
    pub components: Vec<ActionComponent>,
}

/// One action component.
#[derive(Debug, Serialize, schemars::JsonSchema)]
pub struct ActionComponent {
    /// `heading_change` or `speed`.
    pub name: &'static str,
    /// How the environment reads it.
    pub meaning: &'static str,
    /// The turn limit per step (heading).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_turn_deg: Option<f64>,
    /// The speed range (speed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub range_mps: Option<[f64; 2]>,
}

/// A trained policy named on the command line: a run directory (its `checkpoint.ckpt`) or a
/// checkpoint file inside one (e.g. `best.ckpt`). Returns the checkpoint and the run's
/// experiment (its `config.toml`).
pub fn checkpoint_of(run: &Path) -> Result<(PathBuf, Experiment)> {
    let (dir, file) = if run.is_dir() {
        let dir = RunDir::at(run);
        let file = dir.checkpoint();
        (dir, file)
    } else if run.is_file() {
        let parent = run.parent().unwrap_or(Path::new("."));
        (RunDir::at(parent), run.to_path_buf())
    } else {
        return Err(Error::Usage(format!(
            "{}: neither a run directory nor a checkpoint file",
            run.display()
        )));
    };
    if !file.is_file() {
        return Err(Error::Usage(format!(
            "{} holds no {}: not a trained run",
            dir.path().display(),
            RunDir::CHECKPOINT
        )));
    }
    Ok((file, dir.read_experiment()?))
}

/// What [`export`] wrote.
#[derive(Debug, Clone)]
pub struct Exported {
    /// `policy.safetensors`.
    pub weights: PathBuf,
    /// `policy.json`.
    pub description: PathBuf,
    /// Tensors written.
    pub tensors: usize,
}

/// One float32 tensor for the safetensors writer.
struct F32Tensor {
    shape: Vec<usize>,
    bytes: Vec<u8>,
}

impl F32Tensor {
    fn new(shape: Vec<usize>, values: &[f32]) -> Self {
        debug_assert_eq!(shape.iter().product::<usize>(), values.len());
        F32Tensor {
            shape,
            bytes: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }
}

impl View for &F32Tensor {
    fn dtype(&self) -> Dtype {
        Dtype::F32
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Borrowed(&self.bytes)
    }
    fn data_len(&self) -> usize {
        self.bytes.len()
    }
}

/// The tensors of one MLP of any depth (`prefix.0`, `.2`, `.4`, …: the Linear layers of a
/// PyTorch `nn.Sequential` with the activation between them), weights transposed to
/// PyTorch's `[out, in]`; and its layer layout for `policy.json`.
fn mlp_tensors(prefix: &str, mlp: &PlainMlp, out: &mut Vec<(String, F32Tensor)>) -> Vec<Layer> {
    let mut layers = Vec::new();
    for (k, layer) in mlp.layers.iter().enumerate() {
        let (d_in, d_out) = (layer.d_in, layer.d_out);
        // The plain network stores `[in][out]` row-major.
        let mut w = vec![0.0f32; d_in * d_out];
        for i in 0..d_in {
            for o in 0..d_out {
                w[o * d_in + i] = layer.w[i * d_out + o];
            }
        }
        let name = format!("{prefix}.{}", 2 * k);
        out.push((
            format!("{name}.weight"),
            F32Tensor::new(vec![d_out, d_in], &w),
        ));
        out.push((
            format!("{name}.bias"),
            F32Tensor::new(vec![d_out], &layer.b),
        ));
        layers.push(Layer {
            weight: format!("{name}.weight"),
            bias: format!("{name}.bias"),
            d_in,
            d_out,
            activation: if k + 1 < mlp.layers.len() {
                match mlp.activation {
                    Activation::Tanh => "tanh",
                    Activation::Relu => "relu",
                }
            } else {
                "none"
            },
        });
    }
    layers
}

/// The observation's components in order (`sim::observation`, paper eqs. 5–8), each divided
/// by its scale from the experiment file.
pub fn observation_components(exp: &Experiment) -> Vec<String> {
    let mut names: Vec<String> = ["d_g", "v_x", "v_y"].map(String::from).to_vec();
    if exp.scenario.observation.goal_vector {
        names.extend(["g_x", "g_y"].map(String::from));
    }
    // One name per slot (nearest-k slots, a multi-agent scenario's other aircraft).
    for k in 0..exp.scenario.obstacle_slots() {
        names.extend(["p_y", "d"].map(|c| format!("obstacle{k}.{c}")));
    }
    let learner = exp.scenario.intruder_slot_width() > 7;
    for j in 0..exp.scenario.intruder_slots() {
        names.extend(
            ["p_x", "p_y", "v_x", "v_y", "d", "vref_x", "vref_y"]
                .map(|c| format!("intruder{j}.{c}")),
        );
        if learner {
            names.push(format!("intruder{j}.learner"));
        }
    }
    names
}

/// What an export takes from a checkpoint of any algorithm.
struct Parts {
    algorithm: String,
    global_step: u64,
    seed: u64,
    actor: PlainMlp,
    actor_output: &'static str,
    critics: Vec<(&'static str, PlainMlp, &'static str)>,
    log_std: Option<Vec<f32>>,
    log_std_meaning: String,
    sort: Option<crate::agents::ppo::slots::SlotSort>,
    closest_approach: Option<crate::agents::ppo::closest_approach::ClosestApproach>,
    normalizer: NormalizerLayout,
    squash: &'static str,
}

const NORMALIZER_FORMULA: &str = "float32(clip((float64(obs) − mean) / sqrt(var + epsilon), −clip, clip)); \
                                  the identity when enabled is false";

/// The networks of a PPO or PPO-Lagrangian checkpoint.
fn ppo_parts(file: &Path, exp: &Experiment) -> Result<Parts> {
    use crate::agents::nn::flat::MlpParams;
    let ck = checkpoint::load(file, &exp.scenario, &Device::flex())?;
    let net = ck.plain();
    let norm = &ck.state.obs_norm;
    let mut critics = vec![(
        "critic",
        net.critic.clone(),
        if ck.state.critic_dim.is_some() {
            "MAPPO's centralised state value (of the normalised observation then the global \
             state, or the global state alone, as [algorithm.mappo] critic_input says; in \
             scaled-reward units): used in training only"
        } else {
            "the state value (of the normalised observation, in scaled-reward units)"
        },
    )];
    if let Some(cc) = &ck.model.cost_critic {
        critics.push((
            "cost_critic",
            PlainMlp::from_params(&MlpParams::from_module(cc), cc.activation),
            "the expected discounted cost (conflict steps) of the normalised observation",
        ));
    }
    Ok(Parts {
        algorithm: ck.state.algorithm.clone(),
        global_step: ck.state.global_step,
        seed: ck.state.seed,
        actor_output: "the Gaussian policy's mean: the deterministic action",
        actor: net.actor.clone(),
        critics,
        log_std: Some(net.log_std.clone()),
        log_std_meaning:
            "the Gaussian's state-independent log standard deviation per action component".into(),
        sort: norm.sort,
        closest_approach: norm.closest_approach,
        normalizer: NormalizerLayout {
            enabled: norm.enabled,
            mean: norm.stats.mean.clone(),
            var: norm.stats.var.clone(),
            epsilon: NORMALIZER_EPSILON,
            clip: norm.clip,
            formula: NORMALIZER_FORMULA,
        },
        squash: "none",
    })
}

/// The networks of a SAC checkpoint.
fn sac_parts(file: &Path, exp: &Experiment) -> Result<Parts> {
    let ck = crate::agents::sac::checkpoint::load(file, &exp.scenario)?;
    let (a, c) = (
        ck.state.networks.actor.activation,
        ck.state.networks.critic.activation,
    );
    let d = ck.state.obs_dim;
    let [lo, hi] = ck.state.log_std_clamp;
    let q = "Q(obs, action): the soft action value of [observation, action] side by side";
    Ok(Parts {
        algorithm: "sac".into(),
        global_step: ck.state.global_step,
        seed: ck.state.seed,
        actor: PlainMlp::from_params(&ck.params.actor, a),
        actor_output: "2·dim values: the squashed Gaussian's mean μ (the deterministic action is \
                       tanh μ), then its raw log standard deviation",
        critics: vec![
            ("critic", PlainMlp::from_params(&ck.params.q[0], c), q),
            ("critic2", PlainMlp::from_params(&ck.params.q[1], c), q),
        ],
        log_std: None,
        log_std_meaning: format!(
            "state-dependent: the actor's last dim outputs, clamped to [{lo}, {hi}]; a sample is \
             tanh(μ + exp(log σ)·ε)"
        ),
        sort: None,
        closest_approach: None,
        normalizer: NormalizerLayout {
            enabled: false,
            mean: vec![0.0; d],
            var: vec![1.0; d],
            epsilon: NORMALIZER_EPSILON,
            clip: 0.0,
            formula: NORMALIZER_FORMULA,
        },
        squash: "tanh",
    })
}

/// Exports the policy of `run` (see [`checkpoint_of`]) into `out` (created; the two files
/// are replaced atomically if there).
pub fn export(run: &Path, out: &Path) -> Result<Exported> {
    let (file, exp) = checkpoint_of(run)?;
    let header = crate::agents::checkpoint::peek(&file)?;
    let parts = match header.algorithm.as_str() {
        "sac" => sac_parts(&file, &exp)?,
        _ => ppo_parts(&file, &exp)?,
    };
    let mut tensors = Vec::new();
    let actor = mlp_tensors("actor", &parts.actor, &mut tensors);
    let mut critic_layouts: HashMap<&str, NetworkLayout> = HashMap::new();
    for (name, net, output) in &parts.critics {
        let layers = mlp_tensors(name, net, &mut tensors);
        critic_layouts.insert(name, NetworkLayout { layers, output });
    }
    if let Some(ls) = &parts.log_std {
        tensors.push(("log_std".to_string(), F32Tensor::new(vec![ls.len()], ls)));
    }
    // One metadata entry, so that the header (a hash map in the writer) is the same bytes on
    // every export of the same checkpoint.
    let metadata = HashMap::from([(
        "uas_workbench".to_string(),
        json!({
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "experiment": exp.scenario.name,
            "description": DESCRIPTION,
        })
        .to_string(),
    )]);
    let weights =
        safetensors::serialize(tensors.iter().map(|(n, t)| (n.as_str(), t)), Some(metadata))
            .map_err(|e| Error::Runtime(format!("serialising {WEIGHTS}: {e}")))?;

    let components = observation_components(&exp);
    debug_assert_eq!(components.len(), exp.scenario.observation_dim());
    let d = &exp.scenario.dynamics;
    let mut action = vec![ActionComponent {
        name: "heading_change",
        meaning: "turn by a · max_turn_deg this step (a clipped to [-1, 1])",
        max_turn_deg: Some(d.max_turn_deg),
        range_mps: None,
    }];
    if d.speed_control {
        action.push(ActionComponent {
            name: "speed",
            meaning: "fly at lo + (hi − lo) · (a + 1) / 2 m/s this step (a clipped to [-1, 1])",
            max_turn_deg: None,
            range_mps: Some(d.speed_range_mps),
        });
    }
    let description = PolicyDescription {
        format: FORMAT,
        format_version: FORMAT_VERSION,
        algorithm: parts.algorithm,
        experiment: exp.scenario.name.clone(),
        source: file.display().to_string(),
        global_step: parts.global_step,
        seed: parts.seed,
        weights: WEIGHTS,
        weight_layout: "PyTorch nn.Linear: weight [out, in], bias [out], y = x @ weight.T + bias; \
                        float32; every network is nn.Sequential(Linear, act, …, Linear, act, \
                        Linear) with the activation each hidden layer names (tanh or relu), \
                        the Linear layers at the even indices",
        observation: ObservationLayout {
            dim: exp.scenario.observation_dim(),
            components,
        },
        intruder_sort: parts.sort.map(|s| SortLayout {
            slots: s.slots,
            key: crate::sim::observation::INTRUDER_DISTANCE,
            formula: SORT_FORMULA,
            urgency: s.urgency.map(|u| UrgencyLayout {
                position: crate::sim::observation::INTRUDER_POSITION,
                vref: crate::sim::observation::INTRUDER_VREF,
                separation_m: u.separation_m,
                position_scale_m: u.position_scale_m,
                velocity_scale_mps: u.velocity_scale_mps,
                horizon_s: u.horizon_s,
                formula: URGENCY_FORMULA,
            }),
        }),
        intruder_closest_approach: parts.closest_approach.map(|c| ClosestApproachLayout {
            slots: c.slots,
            position: crate::sim::observation::INTRUDER_POSITION,
            vref: crate::sim::observation::INTRUDER_VREF,
            position_scale_m: c.position_scale_m,
            velocity_scale_mps: c.velocity_scale_mps,
            horizon_s: c.horizon_s,
            formula: CLOSEST_APPROACH_FORMULA,
        }),
        normalizer: parts.normalizer,
        actor: NetworkLayout {
            layers: actor,
            output: parts.actor_output,
        },
        critic: critic_layouts
            .remove("critic")
            .expect("every algorithm exports a critic"),
        critic2: critic_layouts.remove("critic2"),
        cost_critic: critic_layouts.remove("cost_critic"),
        log_std: LogStd {
            tensor: parts.log_std.is_some().then_some("log_std"),
            meaning: parts.log_std_meaning,
        },
        action: ActionLayout {
            dim: exp.scenario.action_dim(),
            squash: parts.squash,
            clip: [-1.0, 1.0],
            components: action,
        },
    };
    // Through a JSON value, whose objects keep their keys sorted: the file's text does not
    // depend on the declaration order below.
    let description = serde_json::to_value(&description).expect("the description serialises");
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let weights_path = out.join(WEIGHTS);
    let description_path = out.join(DESCRIPTION);
    atomic_write(&weights_path, &weights)?;
    let text = serde_json::to_string_pretty(&description).expect("JSON value serialises");
    atomic_write(&description_path, text.as_bytes())?;
    Ok(Exported {
        weights: weights_path,
        description: description_path,
        tensors: tensors.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agents::ppo::PpoPolicy;
    use crate::sim::{Env, make_env};
    use std::sync::Arc;

    /// The exported tensors, read back with the safetensors crate, give the Rust policy's
    /// actions (normaliser included) on observations the environment produces.
    #[test]
    fn export_round_trip() {
        let run = Path::new("experiments/trained/static_circle/seed1");
        let out = tempfile::tempdir().unwrap();
        let written = export(run, out.path()).unwrap();
        assert_eq!(written.tensors, 13);
        let bytes = std::fs::read(&written.weights).unwrap();
        let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
        let f32s = |name: &str| -> (Vec<usize>, Vec<f32>) {
            let t = st.tensor(name).unwrap();
            assert_eq!(t.dtype(), Dtype::F32);
            let v = t
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                .collect();
            (t.shape().to_vec(), v)
        };
        let desc: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&written.description).unwrap()).unwrap();
        assert_eq!(desc["format"], FORMAT);
        let mean: Vec<f64> = serde_json::from_value(desc["normalizer"]["mean"].clone()).unwrap();
        let var: Vec<f64> = serde_json::from_value(desc["normalizer"]["var"].clone()).unwrap();
        let clip = desc["normalizer"]["clip"].as_f64().unwrap();

        let (_, exp) = checkpoint_of(run).unwrap();
        let exp = Arc::new(exp);
        let mut policy = PpoPolicy::load(&run.join(RunDir::CHECKPOINT), &exp.scenario).unwrap();
        let mut env = make_env(&exp.scenario, 7);
        let mut obs = vec![0.0f32; exp.scenario.observation_dim()];
        env.reset(Some(7), &mut obs);
        let mut worst = 0.0f32;
        for _ in 0..200 {
            // The exported network, evaluated naively in f64 from the files alone.
            let mut x: Vec<f64> = obs
                .iter()
                .zip(mean.iter().zip(&var))
                .map(|(&o, (&m, &v))| {
                    (((o as f64 - m) / (v + NORMALIZER_EPSILON).sqrt()) as f32)
                        .clamp(-clip as f32, clip as f32) as f64
                })
                .collect();
            for k in [0, 2, 4] {
                let (shape, w) = f32s(&format!("actor.{k}.weight"));
                let (_, b) = f32s(&format!("actor.{k}.bias"));
                let (d_out, d_in) = (shape[0], shape[1]);
                x = (0..d_out)
                    .map(|o| {
                        let y = b[o] as f64
                            + (0..d_in)
                                .map(|i| w[o * d_in + i] as f64 * x[i])
                                .sum::<f64>();
                        if k < 4 { y.tanh() } else { y }
                    })
                    .collect();
            }
            let mut action = vec![0.0f32; exp.scenario.action_dim()];
            policy.mean_action(&obs, &mut action);
            for (a, e) in action.iter().zip(&x) {
                worst = worst.max((a - *e as f32).abs());
            }
            if env.step(&action, &mut obs).done() {
                env.reset(None, &mut obs);
            }
        }
        assert!(worst < 1e-5, "exported network differs by {worst}");
    }
}
