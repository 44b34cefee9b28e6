//! Time series: the training log's plotted columns and the validation points.

use super::*;

/// The series of each validation point (`Recorder::log_eval_row`): entity, legend name,
/// colour; `test/success_rate` only with `--test-curve`.
pub(super) const EVAL_SERIES: [(&str, &str, [u8; 3]); 5] = [
    (
        "validation/success_rate",
        "validation success",
        [255, 127, 14],
    ),
    (
        "validation/min_separation_p5_m",
        "validation min sep p5 (m)",
        [31, 119, 180],
    ),
    (
        "validation/path_ratio",
        "validation path ratio",
        [44, 160, 44],
    ),
    (
        "validation/mean_return",
        "validation mean return",
        [148, 103, 189],
    ),
    (
        "test/success_rate",
        "test success (measurement only)",
        [214, 39, 40],
    ),
];

/// Width of plotted lines (points): wide enough to read on a laptop screen.
const LINE_WIDTH: f32 = 2.0;

impl Recorder {
    pub(super) fn log_series_styles(&self) -> Result<()> {
        let train: Vec<(String, &str, [u8; 3])> = self
            .metrics
            .iter()
            .filter_map(|m| match m.plot {
                Plot::Series { color, .. } => Some((format!("train/{}", m.name), m.name, color)),
                _ => None,
            })
            .collect();
        self.log_styles(&train)?;
        self.log_styles(&EVAL_SERIES)
    }

    /// Names, colours and widths of plotted series, once (static).
    pub(super) fn log_styles(&self, styles: &[(impl AsRef<str>, &str, [u8; 3])]) -> Result<()> {
        for (entity, name, [r, g, b]) in styles {
            self.check(
                self.rec.log_static(
                    entity.as_ref(),
                    &SeriesLines::new()
                        .with_names([*name])
                        .with_colors([Color::from_rgb(*r, *g, *b)])
                        .with_widths([LINE_WIDTH]),
                ),
            )?;
        }
        Ok(())
    }

    /// Logs one validation evaluation on the `step` timeline: `validation/<column>`, and
    /// `test/success_rate` when the row has the test protocol's count.
    pub fn log_eval_row(&self, row: &EvalRow) -> Result<()> {
        self.rec.reset_time();
        self.rec.set_time_sequence("step", row.step as i64);
        // In the order of `EVAL_SERIES`.
        let values = [
            Some(row.success_rate),
            row.min_separation_p5_m,
            row.path_ratio,
            Some(row.mean_return),
            row.test_successes
                .zip(row.test_episodes)
                .map(|(k, n)| k as f64 / n.max(1) as f64),
        ];
        for ((entity, _, _), v) in EVAL_SERIES.iter().zip(values) {
            if let Some(v) = v.filter(|v| v.is_finite()) {
                self.check(self.rec.log(*entity, &Scalars::single(v)))?;
            }
        }
        Ok(())
    }

    /// Logs one training-log row on the `step` timeline (the plotted metrics).
    pub fn log_training_row(&self, row: &LogRow) -> Result<()> {
        self.rec.reset_time();
        self.rec.set_time_sequence("step", row.step as i64);
        for m in self.metrics.iter().filter(|m| m.plot != Plot::None) {
            let v = row.get(m.name);
            if v.is_finite() {
                self.check(
                    self.rec
                        .log(format!("train/{}", m.name), &Scalars::single(v)),
                )?;
            }
        }
        Ok(())
    }
}
