//! The comparison recording (`comparison.rrd`).

use std::path::Path;

use crate::agents::log::{CORE, Plot};
use crate::app::figures::curves::PALETTE;
use crate::app::study::{ComparePlan, RunResult};
use crate::error::{Error, Result};

/// The rerun application id of comparison recordings.
const APPLICATION: &str = "uas_workbench_compare";

/// `comparison.rrd`: every variant's training curves, one blueprint.
pub fn record(path: &Path, plan: &ComparePlan, results: &[RunResult]) -> Result<()> {
    use crate::app::recording::blueprint::{self, Node, Opening};
    use rerun::external::re_sdk_types::blueprint::components::ContainerKind;
    let fail =
        |e: &dyn std::fmt::Display| Error::Runtime(format!("recording {}: {e}", path.display()));
    // The plotted core metrics (every algorithm reports them: variants of different
    // algorithms overlay), then the plotted metrics every compared run's log shares.
    let shared = |name: &str| {
        results.iter().all(|r| {
            r.log
                .first()
                .is_some_and(|row| row.algorithm.iter().any(|(m, _)| m.name == name))
        })
    };
    let first: Vec<&str> = results
        .first()
        .and_then(|r| r.log.first())
        .map(|row| {
            row.algorithm
                .iter()
                .filter(|(m, _)| m.plot != Plot::None)
                .map(|(m, _)| m.name)
                .collect()
        })
        .unwrap_or_default();
    let metrics: Vec<&str> = CORE
        .iter()
        .filter(|m| m.plot != Plot::None)
        .map(|m| m.name)
        .chain(first.into_iter().filter(|n| shared(n)))
        .collect();
    // One plot per metric, every variant × seed in it (colour = variant), spanning the
    // longest run.
    let views: Vec<Node> = metrics
        .iter()
        .map(|m| Node::view("TimeSeries", *m, &[format!("+ /compare/{m}/**")]))
        .collect();
    let last = results
        .iter()
        .filter_map(|r| r.log.last().map(|row| row.step))
        .max()
        .unwrap_or(0);
    let rec = rerun::RecordingStreamBuilder::new(APPLICATION)
        .recording_name(format!("compare {}", plan.experiment))
        .save(path)
        .map_err(|e| fail(&e))?;
    blueprint::send(
        &rec,
        APPLICATION,
        &Node::container(ContainerKind::Grid, views, None),
        &Opening {
            timeline: "step",
            extent: Some([0, last as i64]),
        },
    )
    .map_err(|e| fail(&e))?;
    for (k, v) in plan.variants.iter().enumerate() {
        let c = PALETTE[k % PALETTE.len()];
        for r in results.iter().filter(|r| r.variant == v.name) {
            for m in &metrics {
                rec.log_static(
                    format!("compare/{m}/{}/seed{}", v.name, r.seed),
                    &rerun::SeriesLines::new()
                        .with_names([format!("{} seed {}", v.name, r.seed)])
                        .with_colors([rerun::Color::from_rgb(c.0, c.1, c.2)])
                        .with_widths([2.0]),
                )
                .map_err(|e| fail(&e))?;
            }
            for row in &r.log {
                rec.set_time_sequence("step", row.step as i64);
                let vals = metrics.iter().map(|m| row.get(m));
                for (m, val) in metrics.iter().zip(vals) {
                    if val.is_finite() {
                        rec.log(
                            format!("compare/{m}/{}/seed{}", v.name, r.seed),
                            &rerun::Scalars::single(val),
                        )
                        .map_err(|e| fail(&e))?;
                    }
                }
            }
        }
    }
    rec.flush_blocking().map_err(|e| fail(&e))?;
    rec.disconnect();
    Ok(())
}
