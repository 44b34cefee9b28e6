//! The comparison's plots (`workbench compare`): reward curves per variant and the
//! protocol's scores per run.

use std::path::Path;

use plotters::prelude::*;

use crate::agents::log::LogRow;
use crate::app::figures::canvas::{FONT, draw_err, save_png, text};
use crate::app::figures::curves::{self, Band, PALETTE, band};
use crate::app::study::{ComparePlan, RunResult};
use crate::error::Result;
use crate::protocol::mean_sd;

/// `reward_curves.png`: episode reward mean per variant, mean and min–max band over seeds.
pub fn reward_curves(path: &Path, plan: &ComparePlan, results: &[RunResult]) -> Result<()> {
    let bands: Vec<(String, Band)> = plan
        .variants
        .iter()
        .filter_map(|v| {
            let logs: Vec<Vec<LogRow>> = results
                .iter()
                .filter(|r| r.variant == v.name)
                .map(|r| r.log.clone())
                .collect();
            band(&logs).map(|b| (v.name.clone(), b))
        })
        .collect();
    let caption = format!(
        "{}: episode reward mean per variant, min–max over {} seeds (training rewards differ)",
        plan.experiment,
        plan.seeds.len()
    );
    save_png(path, 1100, 650, |root| {
        curves::reward_curves(root, &caption, &bands)
    })
}

/// A categorical strip chart: one column per variant name, y from 0 to `y_max`.
fn strip_chart<'a, 'b: 'a>(
    area: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    caption: &str,
    y_max: f64,
    y_desc: &str,
    names: &[String],
) -> std::result::Result<
    ChartContext<
        'a,
        BitMapBackend<'b>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    String,
> {
    let n = names.len() as f64;
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 18))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..n - 0.5, 0.0..y_max)
        .map_err(draw_err)?;
    let label = |x: &f64| {
        let k = x.round();
        if (x - k).abs() < 1e-6 && k >= 0.0 {
            names.get(k as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(names.len() * 2 + 1)
        .x_label_formatter(&label)
        .y_desc(y_desc)
        .label_style(text(14))
        .axis_desc_style(text(16))
        .draw()
        .map_err(draw_err)?;
    Ok(chart)
}

/// `success_min_separation.png`: success rate per run, and the per-episode minimum
/// separations of every run against the separation standard.
pub fn scores(path: &Path, plan: &ComparePlan, results: &[RunResult]) -> Result<()> {
    let sep = results.first().map(|r| r.eval.separation_m).unwrap_or(0.0);
    save_png(path, 1300, 620, |root| {
        let (left, right) = root.split_horizontally(520);
        let n = plan.variants.len() as f64;
        let names: Vec<String> = plan.variants.iter().map(|v| v.name.clone()).collect();
        let mut chart = strip_chart(
            &left,
            "success rate per run (dots) and mean (bar)",
            1.05,
            "success rate (protocol)",
            &names,
        )?;
        for (k, v) in plan.variants.iter().enumerate() {
            let c = PALETTE[k % PALETTE.len()];
            let rs: Vec<f64> = results
                .iter()
                .filter(|r| r.variant == v.name)
                .map(|r| r.eval.success_rate)
                .collect();
            let m = mean_sd(&rs).0;
            let x = k as f64;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(x - 0.3, m), (x + 0.3, m)],
                    c.stroke_width(3),
                )))
                .map_err(draw_err)?;
            chart
                .draw_series(rs.iter().enumerate().map(|(j, s)| {
                    Circle::new(
                        (x - 0.15 + 0.3 * j as f64 / rs.len().max(1) as f64, *s),
                        5,
                        c.filled(),
                    )
                }))
                .map_err(draw_err)?;
        }
        let hi = results
            .iter()
            .flat_map(|r| r.eval.per_episode.iter().map(|m| m.min_separation_m as f64))
            .filter(|x| x.is_finite())
            .fold(sep.max(1.0), f64::max)
            * 1.05;
        let mut chart = strip_chart(
            &right,
            "per-episode minimum separation, all seeds",
            hi,
            "minimum separation (m)",
            &names,
        )?;
        for (k, v) in plan.variants.iter().enumerate() {
            let c = PALETTE[k % PALETTE.len()];
            let pts: Vec<f64> = results
                .iter()
                .filter(|r| r.variant == v.name)
                .flat_map(|r| r.eval.per_episode.iter().map(|m| m.min_separation_m as f64))
                .filter(|x| x.is_finite())
                .collect();
            chart
                .draw_series(pts.iter().enumerate().map(|(j, d)| {
                    // Deterministic jitter spreads the strip.
                    let jit = ((j * 2654435761usize) % 1000) as f64 / 1000.0 - 0.5;
                    Circle::new((k as f64 + 0.6 * jit, *d), 2, c.mix(0.5).filled())
                }))
                .map_err(draw_err)?;
        }
        if sep > 0.0 {
            let orange = RGBColor(255, 127, 14);
            chart
                .draw_series(LineSeries::new(
                    [(-0.5, sep), (n - 0.5, sep)],
                    orange.stroke_width(2),
                ))
                .map_err(draw_err)?
                .label(format!("separation {sep} m"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], orange.stroke_width(2))
                });
            chart
                .configure_series_labels()
                .label_font(text(14))
                .background_style(WHITE.mix(0.85))
                .draw()
                .map_err(draw_err)?;
        }
        Ok(())
    })
}
