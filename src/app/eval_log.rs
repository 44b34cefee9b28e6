//! The evaluation log of a run (`eval_log.csv`): one row per validation evaluation during
//! training, and — with `workbench run --test-curve` — the test protocol's count at the same
//! points, for measurement only (never for choosing a policy).

use serde::{Deserialize, Serialize};

use crate::protocol::Summary;
use crate::protocol::summary::{MIN_SEPARATION, PATH_RATIO};

/// One evaluation point. Columns are the field names; the CSV is read by name, so logs
/// without a newer column still read.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct EvalRow {
    /// Environment steps trained when the policy was evaluated.
    pub step: u64,
    /// Seconds of training then (wall clock).
    pub wall_time_s: f64,
    /// Validation episodes.
    pub episodes: usize,
    /// Validation successes.
    pub successes: usize,
    /// Validation success rate.
    pub success_rate: f64,
    /// Validation episodes with a conflict.
    pub conflict_episodes: usize,
    /// 5th percentile of the per-episode minimum separation (m); empty without hazards.
    pub min_separation_p5_m: Option<f64>,
    /// Mean path length over straight-line distance of episodes that reached the goal.
    pub path_ratio: Option<f64>,
    /// Mean return.
    pub mean_return: f64,
    /// Test-protocol successes at this point (`--test-curve` only).
    #[serde(default)]
    pub test_successes: Option<usize>,
    /// Test-protocol episodes (`--test-curve` only).
    #[serde(default)]
    pub test_episodes: Option<usize>,
    /// Seconds this row's test-protocol run took (`--test-curve` only). `wall_time_s`
    /// includes it and every earlier one: the run's own time at this row is `wall_time_s`
    /// minus the sum of `test_time_s` up to and including it.
    #[serde(default)]
    pub test_time_s: Option<f64>,
}

impl EvalRow {
    /// The row of a validation summary at `step`.
    pub fn new(step: u64, wall_time_s: f64, v: &Summary, test: Option<(&Summary, f64)>) -> Self {
        EvalRow {
            step,
            wall_time_s,
            episodes: v.episodes,
            successes: v.successes,
            success_rate: v.success_rate,
            conflict_episodes: v.conflict_episodes,
            min_separation_p5_m: v.spread(MIN_SEPARATION).map(|s| s.p5 as f64),
            path_ratio: v.spread(PATH_RATIO).map(|s| s.mean as f64),
            mean_return: v.mean_return,
            test_successes: test.map(|(t, _)| t.successes),
            test_episodes: test.map(|(t, _)| t.episodes),
            test_time_s: test.map(|(_, s)| s),
        }
    }

    /// The selection key: validation successes, then the 5th-percentile separation.
    pub fn score(&self) -> (usize, f64) {
        (
            self.successes,
            self.min_separation_p5_m.unwrap_or(f64::INFINITY),
        )
    }

    /// Whether this row beats `other` on [`EvalRow::score`] (ties keep the earlier one).
    pub fn beats(&self, other: &EvalRow) -> bool {
        let (a, b) = (self.score(), other.score());
        a.0 > b.0 || (a.0 == b.0 && a.1 > b.1)
    }
}

/// The CSV text of an evaluation log.
pub fn to_csv(rows: &[EvalRow]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r).expect("in-memory CSV");
    }
    if rows.is_empty() {
        return String::new();
    }
    String::from_utf8(w.into_inner().expect("in-memory CSV")).expect("UTF-8 CSV")
}

/// Parses an evaluation log.
pub fn from_csv(text: &str) -> Result<Vec<EvalRow>, String> {
    let mut r = csv::Reader::from_reader(text.as_bytes());
    r.deserialize()
        .enumerate()
        .map(|(k, row)| row.map_err(|e| format!("row {}: {e}", k + 1)))
        .collect()
}

/// The best row (see [`EvalRow::beats`]).
pub fn best(rows: &[EvalRow]) -> Option<&EvalRow> {
    rows.iter().fold(None, |b: Option<&EvalRow>, r| match b {
        Some(b) if !r.beats(b) => Some(b),
        _ => Some(r),
    })
}
