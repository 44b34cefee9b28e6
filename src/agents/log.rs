//! The training log: one row per trainer iteration. Every algorithm reports the core metrics
//! ([`CORE`]: what the train loop, the figures' curves, the comparison table and the overlay
//! of several algorithms read), then its own, each declared once in a [`metric_table!`]
//! (name, meaning, how the recording plots it, whether it depends on the wall clock); the
//! CSV header, the recording's series and blueprint views and the reference follow from it.
//!
//! Older `train_log.csv` files lacking a column still read (the value is absent, NaN);
//! columns this build does not know are ignored.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::sim::vec_env::EpisodeStats;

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

/// `Plot::Series`, for the tables.
pub const fn series(view: &'static str, color: [u8; 3]) -> Plot {
    Plot::Series { view, color }
}

/// One column of the training log.
#[derive(Debug, Clone, PartialEq)]
pub struct Metric {
    /// CSV column and recording entity `train/<name>`.
    pub name: &'static str,
    /// What it measures.
    pub meaning: &'static str,
    /// How the recording shows it.
    pub plot: Plot,
    /// Depends on the wall clock (differs between two runs of the same seed).
    pub wall_clock: bool,
}

/// Declares a struct of `f64` metrics and its column table: `$table` lists one [`Metric`]
/// per field in order, `values()` gives the fields in that order.
#[macro_export]
macro_rules! metric_table {
    ($(#[$doc:meta])* $name:ident, $table:ident; $( $field:ident : $meaning:literal, $plot:expr, wall_clock = $wall:literal; )*) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub struct $name {
            $( #[doc = $meaning] pub $field: f64, )*
        }

        impl Default for $name {
            /// Every metric absent (NaN).
            fn default() -> Self {
                $name { $( $field: f64::NAN, )* }
            }
        }

        /// The columns of
        #[doc = concat!("[`", stringify!($name), "`]")]
        /// , in order.
        pub const $table: &[$crate::agents::log::Metric] = &[
            $( $crate::agents::log::Metric {
                name: stringify!($field),
                meaning: $meaning,
                plot: $plot,
                wall_clock: $wall,
            }, )*
        ];

        impl $name {
            /// The values in table order.
            pub fn values(&self) -> Vec<f64> {
                vec![$( self.$field, )*]
            }
            /// The metric called `name`, if this table has it.
            pub fn get(&self, name: &str) -> Option<f64> {
                match name {
                    $( stringify!($field) => Some(self.$field), )*
                    _ => None,
                }
            }
            /// Sets the metric called `name`; false when there is none.
            pub fn set(&mut self, name: &str, v: f64) -> bool {
                match name {
                    $( stringify!($field) => { self.$field = v; true } )*
                    _ => false,
                }
            }
        }
    };
}

metric_table! {
    /// What every algorithm reports per iteration. NaN marks an absent value: no finished
    /// training episode yet, or a column an older log lacks.
    CoreMetrics, CORE;
    wall_time_s: "seconds of training so far (resumed runs include earlier sessions)",
        Plot::None, wall_clock = true;
    episode_return_mean: "mean raw (unscaled) return of the last 100 finished training episodes",
        series("Episode return (train)", [31, 119, 180]), wall_clock = false;
    episode_length_mean: "mean length (steps) of the last 100 finished training episodes",
        series("Episode length (train)", [255, 127, 14]), wall_clock = false;
    success_rate: "share of the last 100 finished training episodes that reached the goal without conflict",
        series("Success rate (train)", [44, 160, 44]), wall_clock = false;
    steps_per_second: "environment steps per second of this iteration",
        Plot::None, wall_clock = true;
    conflict_steps: "conflict steps met during training so far, all environments together (the safe-exploration count)",
        series("Conflict steps (train)", [214, 39, 40]), wall_clock = false;
}

/// Finished training episodes the core metrics average over.
pub const RECENT_EPISODES: usize = 100;

/// Keeps `e` among the last [`RECENT_EPISODES`] finished episodes.
pub fn remember(recent: &mut std::collections::VecDeque<EpisodeStats>, e: EpisodeStats) {
    if recent.len() == RECENT_EPISODES {
        recent.pop_front();
    }
    recent.push_back(e);
}

impl CoreMetrics {
    /// An iteration's core metrics: the means over the `recent` finished episodes (absent
    /// while there are none), the clock and the conflict count (`None`: a resumed run whose
    /// checkpoint did not count them).
    pub fn of(
        recent: &std::collections::VecDeque<EpisodeStats>,
        wall_time_s: f64,
        steps_per_second: f64,
        conflict_steps: Option<u64>,
    ) -> Self {
        let k = recent.len().max(1) as f64;
        let mean = |f: &dyn Fn(&EpisodeStats) -> f64| {
            if recent.is_empty() {
                f64::NAN
            } else {
                recent.iter().map(f).sum::<f64>() / k
            }
        };
        CoreMetrics {
            wall_time_s,
            episode_return_mean: mean(&|e| e.return_),
            episode_length_mean: mean(&|e| e.length as f64),
            success_rate: mean(&|e| e.success as u8 as f64),
            steps_per_second,
            conflict_steps: conflict_steps.map_or(f64::NAN, |c| c as f64),
        }
    }
}

/// One row of the training log: the step, the core metrics and the algorithm's own.
#[derive(Debug, Clone, PartialEq)]
pub struct LogRow {
    /// Environment steps so far, all environments together (the log's key).
    pub step: u64,
    /// What every algorithm reports.
    pub core: CoreMetrics,
    /// The algorithm's own metrics, in its table's order.
    pub algorithm: Vec<(&'static Metric, f64)>,
}

impl LogRow {
    /// A row of `step` with every core metric absent and no algorithm metric.
    pub fn at(step: u64) -> LogRow {
        LogRow {
            step,
            core: CoreMetrics::default(),
            algorithm: Vec::new(),
        }
    }

    /// A row with the algorithm's `values` for the columns of `table`.
    pub fn new(step: u64, core: CoreMetrics, table: &'static [Metric], values: Vec<f64>) -> Self {
        debug_assert_eq!(table.len(), values.len());
        LogRow {
            step,
            core,
            algorithm: table.iter().zip(values).collect(),
        }
    }

    /// The value of the metric called `name` (core or the algorithm's); NaN when absent.
    pub fn get(&self, name: &str) -> f64 {
        self.core
            .get(name)
            .or_else(|| {
                self.algorithm
                    .iter()
                    .find(|(m, _)| m.name == name)
                    .map(|(_, v)| *v)
            })
            .unwrap_or(f64::NAN)
    }

    /// Every column after `step`: the core metrics, then the algorithm's.
    pub fn columns(&self) -> impl Iterator<Item = (&'static Metric, f64)> + '_ {
        CORE.iter()
            .zip(self.core.values())
            .chain(self.algorithm.iter().map(|(m, v)| (*m, *v)))
    }

    /// This row with every wall-clock metric blanked (for determinism comparisons).
    pub fn without_wall_clock(mut self) -> LogRow {
        for m in CORE.iter().filter(|m| m.wall_clock) {
            self.core.set(m.name, f64::NAN);
        }
        for (m, v) in &mut self.algorithm {
            if m.wall_clock {
                *v = f64::NAN;
            }
        }
        self
    }

    /// This row with only the columns called `names` (and the step): the others absent.
    pub fn only(mut self, names: &[&str]) -> LogRow {
        for m in CORE {
            if !names.contains(&m.name) {
                self.core.set(m.name, f64::NAN);
            }
        }
        self.algorithm.retain(|(m, _)| names.contains(&m.name));
        self
    }

    /// The values as bit patterns, step first (for exact comparisons; NaN compares equal).
    pub fn bits(&self) -> Vec<u64> {
        std::iter::once(self.step)
            .chain(self.columns().map(|(_, v)| v.to_bits()))
            .collect()
    }

    fn set(&mut self, name: &str, v: f64) {
        if self.core.set(name, v) {
            return;
        }
        if let Some(slot) = self.algorithm.iter_mut().find(|(m, _)| m.name == name) {
            slot.1 = v;
        } else if let Some(m) = algorithm_metric(name) {
            self.algorithm.push((m, v));
        }
    }
}

/// Position of `m` among every registered algorithm's metrics (rows read back keep their
/// algorithm's table order whatever order the file had).
fn registry_index(m: &Metric) -> usize {
    crate::agents::ALGORITHMS
        .iter()
        .flat_map(|a| (a.metrics)().iter())
        .position(|x| x.name == m.name)
        .unwrap_or(usize::MAX)
}

/// The metric of some registered algorithm called `name` (the core metrics excluded).
pub fn algorithm_metric(name: &str) -> Option<&'static Metric> {
    crate::agents::ALGORITHMS
        .iter()
        .flat_map(|a| (a.metrics)().iter())
        .find(|m| m.name == name)
}

/// The core metric or the metric of some registered algorithm called `name`.
pub fn metric(name: &str) -> Option<&'static Metric> {
    CORE.iter()
        .find(|m| m.name == name)
        .or_else(|| algorithm_metric(name))
}

impl Serialize for LogRow {
    /// A JSON object `{"step": …, "<metric>": value or null, …}` (JSON has no NaN).
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = s.serialize_map(None)?;
        map.serialize_entry("step", &self.step)?;
        for (m, v) in self.columns() {
            map.serialize_entry(m.name, &v.is_finite().then_some(v))?;
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for LogRow {
    /// Reads what [`Serialize`] writes; missing metrics are absent (NaN), unknown ones are
    /// ignored (a newer build's columns).
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        // In the written order: the algorithm's metrics keep their table order.
        let map = serde_json::Map::deserialize(d)?;
        let step = map
            .get("step")
            .and_then(serde_json::Value::as_u64)
            .ok_or_else(|| serde::de::Error::missing_field("step"))?;
        let mut row = LogRow::at(step);
        for (k, v) in &map {
            if k != "step" {
                row.set(k, v.as_f64().unwrap_or(f64::NAN));
            }
        }
        row.algorithm.sort_by_key(|(m, _)| registry_index(m));
        Ok(row)
    }
}

/// The CSV text of a log: header `step,<core metrics…>,<algorithm metrics…>`; absent values
/// as empty cells; values as the shortest text of their f32 (7 significant digits are
/// plenty for a training log and halve its size).
pub fn to_csv(rows: &[LogRow]) -> String {
    let columns: Vec<&'static Metric> = rows
        .first()
        .map(|r| r.algorithm.iter().map(|(m, _)| *m).collect())
        .unwrap_or_default();
    CsvText::new(columns, rows).0
}

/// A training log's CSV text ([`to_csv`]) grown one row at a time, each row formatted once:
/// a run writes it with every checkpoint. (Formatting and rewriting the whole log after
/// every iteration took 15 % of a 30 M-step run's time by its second half: perf.)
#[derive(Debug, Clone)]
pub struct CsvText(String, Vec<&'static str>);

impl CsvText {
    /// The header (the core metrics, then the algorithm's `columns`) and `rows`.
    pub fn new<'m>(columns: impl IntoIterator<Item = &'m Metric>, rows: &[LogRow]) -> Self {
        let mut w = csv::Writer::from_writer(Vec::new());
        let names: Vec<&'static str> = CORE
            .iter()
            .map(|m| m.name)
            .chain(columns.into_iter().map(|m| m.name))
            .collect();
        let header = std::iter::once("step").chain(names.iter().copied());
        w.write_record(header).expect("in-memory CSV");
        let head = String::from_utf8(w.into_inner().expect("in-memory CSV")).expect("UTF-8 CSV");
        let mut text = CsvText(head, names);
        for r in rows {
            text.push(r);
        }
        text
    }

    /// Appends one row (its values in the header's columns).
    pub fn push(&mut self, r: &LogRow) {
        let mut w = csv::Writer::from_writer(Vec::new());
        let cells = std::iter::once(r.step.to_string()).chain(self.1.iter().map(|name| {
            let v = r.get(name);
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
/// absent (NaN); columns this build does not know are ignored. The header names read.
pub fn from_csv(text: &str) -> Result<Vec<LogRow>, String> {
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let headers = r.headers().map_err(|e| format!("header: {e}"))?.clone();
    let step_col = headers
        .iter()
        .position(|h| h == "step")
        .ok_or("no `step` column")?;
    let cols: Vec<(usize, &'static Metric)> = headers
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
            let mut row = LogRow::at(step);
            for (i, m) in &cols {
                let c = cell(*i);
                let v = if c.is_empty() {
                    f64::NAN
                } else {
                    c.parse::<f64>()
                        .map_err(|e| format!("row {}: {} `{c}`: {e}", k + 1, m.name))?
                };
                row.set(m.name, v);
            }
            row.algorithm.sort_by_key(|(m, _)| registry_index(m));
            Ok(row)
        })
        .collect()
}

/// The names of the columns a log's CSV text has (for comparing only what an older log
/// recorded).
pub fn csv_columns(text: &str) -> Vec<String> {
    csv::Reader::from_reader(text.as_bytes())
        .headers()
        .map(|h| h.iter().map(str::to_string).collect())
        .unwrap_or_default()
}
