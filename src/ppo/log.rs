//! The training log: one row per PPO iteration. The metric names are defined here once and
//! used for the CSV header, the recordings and the docs.

use serde::{Deserialize, Serialize};

/// `(column, meaning)` of every training-log metric, in CSV order.
pub const METRICS: &[(&str, &str)] = &[
    (
        "step",
        "environment steps so far, all environments together",
    ),
    (
        "wall_time_s",
        "seconds of training so far (resumed runs include earlier sessions)",
    ),
    (
        "episode_return_mean",
        "mean raw (unscaled) return of the last 100 finished training episodes",
    ),
    (
        "episode_length_mean",
        "mean length (steps) of the last 100 finished training episodes",
    ),
    (
        "success_rate",
        "share of the last 100 finished training episodes that reached the goal without conflict",
    ),
    (
        "policy_loss",
        "clipped surrogate loss, mean over the last epoch's minibatches",
    ),
    (
        "value_loss",
        "value loss (½·squared error, clipped if enabled), same averaging",
    ),
    ("entropy", "Gaussian policy entropy (nats)"),
    (
        "approx_kl",
        "approximate KL(old‖new), k3 estimator, last epoch",
    ),
    (
        "clip_fraction",
        "share of samples whose ratio left [1−ε, 1+ε], last epoch",
    ),
    (
        "explained_variance",
        "1 − Var(returns − values) / Var(returns) of the rollout",
    ),
    ("learning_rate", "Adam learning rate used in this iteration"),
    (
        "steps_per_second",
        "environment steps per second of this iteration (rollout + update)",
    ),
];

/// Serde helpers that write non-finite floats (NaN before the first finished episode) as
/// JSON `null` and read `null` back as NaN, since JSON has no NaN.
pub mod non_finite_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// One row of the training log, fields in [`METRICS`] order.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct LogRow {
    pub step: u64,
    #[serde(with = "non_finite_as_null")]
    pub wall_time_s: f64,
    #[serde(with = "non_finite_as_null")]
    pub episode_return_mean: f64,
    #[serde(with = "non_finite_as_null")]
    pub episode_length_mean: f64,
    #[serde(with = "non_finite_as_null")]
    pub success_rate: f64,
    #[serde(with = "non_finite_as_null")]
    pub policy_loss: f64,
    #[serde(with = "non_finite_as_null")]
    pub value_loss: f64,
    #[serde(with = "non_finite_as_null")]
    pub entropy: f64,
    #[serde(with = "non_finite_as_null")]
    pub approx_kl: f64,
    #[serde(with = "non_finite_as_null")]
    pub clip_fraction: f64,
    #[serde(with = "non_finite_as_null")]
    pub explained_variance: f64,
    #[serde(with = "non_finite_as_null")]
    pub learning_rate: f64,
    #[serde(with = "non_finite_as_null")]
    pub steps_per_second: f64,
}

impl LogRow {
    /// The values in [`METRICS`] order.
    pub fn values(&self) -> [f64; 13] {
        [
            self.step as f64,
            self.wall_time_s,
            self.episode_return_mean,
            self.episode_length_mean,
            self.success_rate,
            self.policy_loss,
            self.value_loss,
            self.entropy,
            self.approx_kl,
            self.clip_fraction,
            self.explained_variance,
            self.learning_rate,
            self.steps_per_second,
        ]
    }
}

/// The CSV text of a log. NaN (no finished episode yet) is written as an empty cell.
pub fn to_csv(rows: &[LogRow]) -> String {
    let mut s = METRICS
        .iter()
        .map(|(n, _)| *n)
        .collect::<Vec<_>>()
        .join(",");
    s.push('\n');
    for r in rows {
        let cells: Vec<String> = r
            .values()
            .iter()
            .enumerate()
            .map(|(k, v)| {
                if v.is_nan() {
                    String::new()
                } else if k == 0 {
                    format!("{}", *v as u64)
                } else {
                    // Shortest round-trip text of the f32 value: 7 significant digits
                    // are plenty for a training log and halve its size.
                    format!("{}", *v as f32)
                }
            })
            .collect();
        s.push_str(&cells.join(","));
        s.push('\n');
    }
    s
}

/// Parses a CSV written by [`to_csv`] (for figures and comparisons).
pub fn from_csv(text: &str) -> Result<Vec<LogRow>, String> {
    let mut lines = text.lines();
    let header = lines.next().ok_or("empty training log")?;
    let want: Vec<&str> = METRICS.iter().map(|(n, _)| *n).collect();
    if header.split(',').collect::<Vec<_>>() != want {
        return Err(format!("unexpected header `{header}`"));
    }
    lines
        .enumerate()
        .map(|(i, line)| {
            let v: Vec<f64> = line
                .split(',')
                .map(|c| {
                    if c.is_empty() {
                        Ok(f64::NAN)
                    } else {
                        c.parse::<f64>()
                    }
                })
                .collect::<Result<_, _>>()
                .map_err(|e| format!("row {}: {e}", i + 1))?;
            if v.len() != want.len() {
                return Err(format!(
                    "row {}: {} cells, expected {}",
                    i + 1,
                    v.len(),
                    want.len()
                ));
            }
            Ok(LogRow {
                step: v[0] as u64,
                wall_time_s: v[1],
                episode_return_mean: v[2],
                episode_length_mean: v[3],
                success_rate: v[4],
                policy_loss: v[5],
                value_loss: v[6],
                entropy: v[7],
                approx_kl: v[8],
                clip_fraction: v[9],
                explained_variance: v[10],
                learning_rate: v[11],
                steps_per_second: v[12],
            })
        })
        .collect()
}
