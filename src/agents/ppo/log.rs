//! The training log: one row per PPO iteration. Each metric is defined once, in the
//! [`training_log!`] table below (name, meaning, how the recording plots it, whether it
//! depends on the wall clock); the row type, the CSV header, the recording's series and
//! blueprint views, and the docs all follow from it.
//!
//! Adding a column: one line in the table, and the trainer fills the new field. Older
//! `train_log.csv` files lacking the column still read (the value is absent, NaN).

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// How the run recording shows a metric.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Plot {
    /// Not plotted.
    None,
    /// A series in the time-series view called `view`, in this colour.
    Series {
        /// Title of the view (metrics with the same title share it).
        view: &'static str,
        /// RGB.
        color: [u8; 3],
    },
}

/// One column of the training log.
pub struct Metric {
    /// CSV column, recording entity `train/<name>`, field of [`LogRow`].
    pub name: &'static str,
    /// What it measures.
    pub meaning: &'static str,
    /// How the recording shows it.
    pub plot: Plot,
    /// Depends on the wall clock (differs between two runs of the same seed).
    pub wall_clock: bool,
    /// The value in a row.
    pub get: fn(&LogRow) -> f64,
    set: fn(&mut LogRow, f64),
}

macro_rules! training_log {
    ($( $field:ident : $meaning:literal, $plot:expr, wall_clock = $wall:literal; )*) => {
        /// One row of the training log (one PPO iteration). NaN marks an absent value: no
        /// finished training episode yet, or a column that an older log lacks.
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub struct LogRow {
            /// Environment steps so far, all environments together (the log's key).
            pub step: u64,
            $( #[doc = $meaning] pub $field: f64, )*
        }

        impl Default for LogRow {
            /// Step 0, every metric absent.
            fn default() -> Self {
                LogRow { step: 0, $( $field: f64::NAN, )* }
            }
        }

        /// Every metric of the log after `step`, in CSV order.
        pub const METRICS: &[Metric] = &[
            $( Metric {
                name: stringify!($field),
                meaning: $meaning,
                plot: $plot,
                wall_clock: $wall,
                get: |r| r.$field,
                set: |r, v| r.$field = v,
            }, )*
        ];
    };
}

const fn series(view: &'static str, color: [u8; 3]) -> Plot {
    Plot::Series { view, color }
}

training_log! {
    wall_time_s: "seconds of training so far (resumed runs include earlier sessions)",
        Plot::None, wall_clock = true;
    episode_return_mean: "mean raw (unscaled) return of the last 100 finished training episodes",
        series("Episode return (train)", [31, 119, 180]), wall_clock = false;
    episode_length_mean: "mean length (steps) of the last 100 finished training episodes",
        series("Episode length (train)", [255, 127, 14]), wall_clock = false;
    success_rate: "share of the last 100 finished training episodes that reached the goal without conflict",
        series("Success rate (train)", [44, 160, 44]), wall_clock = false;
    policy_loss: "clipped surrogate loss, mean over the last epoch's minibatches",
        series("Losses", [214, 39, 40]), wall_clock = false;
    value_loss: "value loss (½·squared error, clipped if enabled), same averaging",
        series("Losses", [148, 103, 189]), wall_clock = false;
    entropy: "Gaussian policy entropy (nats)",
        series("Policy statistics", [140, 86, 75]), wall_clock = false;
    approx_kl: "approximate KL(old‖new), k3 estimator, last epoch",
        series("Policy statistics", [227, 119, 194]), wall_clock = false;
    clip_fraction: "share of samples whose ratio left [1−ε, 1+ε], last epoch",
        series("Policy statistics", [127, 127, 127]), wall_clock = false;
    explained_variance: "1 − Var(returns − values) / Var(returns) of the rollout",
        series("Policy statistics", [188, 189, 34]), wall_clock = false;
    learning_rate: "Adam learning rate used in this iteration",
        series("Optimisation", [31, 119, 180]), wall_clock = false;
    steps_per_second: "environment steps per second of this iteration (rollout + update)",
        Plot::None, wall_clock = true;
    grad_norm: "global gradient norm before clipping, mean over the iteration's minibatch steps",
        series("Optimisation", [23, 190, 207]), wall_clock = false;
    action_std: "standard deviation of the Gaussian policy after the update, mean over action components",
        series("Optimisation", [90, 90, 90]), wall_clock = false;
}

/// The metric called `name`.
pub fn metric(name: &str) -> Option<&'static Metric> {
    METRICS.iter().find(|m| m.name == name)
}

impl LogRow {
    /// This row with every wall-clock metric blanked (for determinism comparisons).
    pub fn without_wall_clock(mut self) -> LogRow {
        for m in METRICS.iter().filter(|m| m.wall_clock) {
            (m.set)(&mut self, f64::NAN);
        }
        self
    }

    /// The values as bit patterns, step first (for exact comparisons; NaN compares equal).
    pub fn bits(&self) -> Vec<u64> {
        std::iter::once(self.step)
            .chain(METRICS.iter().map(|m| (m.get)(self).to_bits()))
            .collect()
    }
}

impl Serialize for LogRow {
    /// A JSON object `{"step": …, "<metric>": value or null, …}` (JSON has no NaN).
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = s.serialize_map(Some(1 + METRICS.len()))?;
        map.serialize_entry("step", &self.step)?;
        for m in METRICS {
            let v = (m.get)(self);
            map.serialize_entry(m.name, &v.is_finite().then_some(v))?;
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for LogRow {
    /// Reads what [`Serialize`] writes; missing metrics are absent (NaN), unknown ones are
    /// ignored (a newer build's columns).
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let map = std::collections::BTreeMap::<String, Option<f64>>::deserialize(d)?;
        let mut row = LogRow {
            step: map
                .get("step")
                .copied()
                .flatten()
                .ok_or_else(|| serde::de::Error::missing_field("step"))? as u64,
            ..LogRow::default()
        };
        for m in METRICS {
            if let Some(Some(v)) = map.get(m.name) {
                (m.set)(&mut row, *v);
            }
        }
        Ok(row)
    }
}

/// The CSV text of a log: header `step,<metrics…>`; absent values as empty cells; values
/// as the shortest text of their f32 (7 significant digits are plenty for a training log
/// and halve its size).
pub fn to_csv(rows: &[LogRow]) -> String {
    CsvText::new(rows).0
}

/// A training log's CSV text ([`to_csv`]) grown one row at a time, each row formatted once:
/// a run writes it with every checkpoint. (Formatting and rewriting the whole log after
/// every iteration took 15 % of a 30 M-step run's time by its second half: perf.)
#[derive(Debug, Clone)]
pub struct CsvText(String);

impl CsvText {
    /// The header and `rows`.
    pub fn new(rows: &[LogRow]) -> Self {
        let mut w = csv::Writer::from_writer(Vec::new());
        let header = std::iter::once("step").chain(METRICS.iter().map(|m| m.name));
        w.write_record(header).expect("in-memory CSV");
        let mut text =
            CsvText(String::from_utf8(w.into_inner().expect("in-memory CSV")).expect("UTF-8 CSV"));
        for r in rows {
            text.push(r);
        }
        text
    }

    /// Appends one row.
    pub fn push(&mut self, r: &LogRow) {
        let mut w = csv::Writer::from_writer(Vec::new());
        let cells = std::iter::once(r.step.to_string()).chain(METRICS.iter().map(|m| {
            let v = (m.get)(r);
            if v.is_nan() {
                String::new()
            } else {
                format!("{}", v as f32)
            }
        }));
        w.write_record(cells).expect("in-memory CSV");
        self.0.push_str(
            std::str::from_utf8(&w.into_inner().expect("in-memory CSV")).expect("UTF-8 CSV"),
        );
    }

    /// The text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

/// Parses a training log by header name: `step` is required; metrics the file lacks are
/// absent (NaN); columns this build does not know are ignored.
pub fn from_csv(text: &str) -> Result<Vec<LogRow>, String> {
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let headers = r.headers().map_err(|e| format!("header: {e}"))?.clone();
    let step_col = headers
        .iter()
        .position(|h| h == "step")
        .ok_or("no `step` column")?;
    let cols: Vec<(usize, &Metric)> = headers
        .iter()
        .enumerate()
        .filter_map(|(i, h)| metric(h).map(|m| (i, m)))
        .collect();
    r.records()
        .enumerate()
        .map(|(k, rec)| {
            let rec = rec.map_err(|e| format!("row {}: {e}", k + 1))?;
            let cell = |i: usize| rec.get(i).unwrap_or("");
            let step = cell(step_col)
                .parse::<u64>()
                .map_err(|e| format!("row {}: step `{}`: {e}", k + 1, cell(step_col)))?;
            let mut row = LogRow {
                step,
                ..LogRow::default()
            };
            for (i, m) in &cols {
                let c = cell(*i);
                if !c.is_empty() {
                    let v = c
                        .parse::<f64>()
                        .map_err(|e| format!("row {}: {} `{c}`: {e}", k + 1, m.name))?;
                    (m.set)(&mut row, v);
                }
            }
            Ok(row)
        })
        .collect()
}
