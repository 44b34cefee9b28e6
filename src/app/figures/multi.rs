//! Figures of a multi-agent scenario: one test episode with every aircraft in its own colour
//! (track, separation rings along it, start and goal region), and every pair of aircraft's
//! closest approach per test episode against the separation standard.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::canvas::{FONT, circle_points, draw_err, text};
use super::curves::legend;
use super::map::{GOAL_GREEN, MapChart, SEP_RED, plus};
use crate::experiment::Experiment;
use crate::protocol::multi::{MultiEpisode, PairSummary};

/// Aircraft `k`'s colour in figures and recordings alike: matplotlib's tab10 without its red,
/// which marks conflicts (nine colours, so eight aircraft never share one).
pub fn aircraft_rgb(k: usize) -> [u8; 3] {
    const COLOURS: [[u8; 3]; 9] = [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
        [188, 189, 34],
        [23, 190, 207],
    ];
    COLOURS[k % COLOURS.len()]
}

/// Aircraft `k`'s colour.
fn colour(k: usize) -> RGBColor {
    let [r, g, b] = aircraft_rgb(k);
    RGBColor(r, g, b)
}

/// Every aircraft's start region (its box widened by `multi.jitter_m`) and goal region (the
/// radius widened by the jitter, dashed: where the goal's centre may lie plus the region),
/// in its colour, and the arrow from start to goal.
pub fn layout<'a, 'b: 'a>(chart: &mut MapChart<'a, 'b>, exp: &Experiment) -> Result<(), String> {
    let s = &exp.scenario;
    let j = s.multi_settings().jitter_m;
    for k in 0..s.aircraft.len() {
        let c = colour(k);
        let b = s.aircraft_start(k);
        let (x0, x1, y0, y1) = (b.x_m[0] - j, b.x_m[1] + j, b.y_m[0] - j, b.y_m[1] + j);
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)],
                c.stroke_width(2),
            )))
            .map_err(draw_err)?;
        let g = s.aircraft_goal(k);
        chart
            .draw_series(std::iter::once(PathElement::new(
                circle_points((g[0], g[1]), s.goal.radius_m, 64),
                c.stroke_width(2),
            )))
            .map_err(draw_err)?;
        let who = match s.aircraft[k].control.baseline() {
            None => "learner".to_string(),
            Some(name) => name.to_string(),
        };
        let from = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![from, (g[0], g[1])],
                c.mix(0.35).stroke_width(1),
            )))
            .map_err(draw_err)?
            .label(format!("aircraft {k} ({who}): start box, goal region"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
    }
    Ok(())
}

/// Every aircraft's track of `ep`, with a ring of half the separation standard every `every`
/// steps (two rings touching: the aircraft are at the standard), its start '+' and goal
/// region; the scripted intruders' tracks in black.
pub fn episode<'a, 'b: 'a>(
    chart: &mut MapChart<'a, 'b>,
    exp: &Experiment,
    ep: &MultiEpisode,
    every: usize,
) -> Result<(), String> {
    let half = exp.scenario.safety.separation_m / 2.0;
    let learners: Vec<bool> = exp
        .scenario
        .aircraft
        .iter()
        .map(|a| a.control.baseline().is_none())
        .collect();
    for (k, flight) in ep.flights.aircraft.iter().enumerate() {
        let c = colour(k);
        let pts: Vec<(f64, f64)> = flight
            .states
            .iter()
            .map(|p| (p[0] as f64, p[1] as f64))
            .collect();
        let who = match exp.scenario.aircraft[k].control.baseline() {
            None => "learner".to_string(),
            Some(name) => name.to_string(),
        };
        chart
            .draw_series(std::iter::once(PathElement::new(
                pts.clone(),
                c.stroke_width(2),
            )))
            .map_err(draw_err)?
            .label(format!("aircraft {k} ({who})"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
        for &(x, y) in pts.iter().step_by(every.max(1)) {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    circle_points((x, y), half, 36),
                    c.mix(if learners[k] { 0.6 } else { 0.35 }).stroke_width(1),
                )))
                .map_err(draw_err)?;
        }
        if let Some(&(x, y)) = pts.first() {
            plus(chart, (x, y), 9, c.stroke_width(3), None)?;
        }
    }
    // Goal regions: the aircraft's goal is where its track ends up heading; the episode's
    // own (jittered) goals are in the per-agent rows, the file's centres drawn here.
    for k in 0..ep.flights.aircraft.len() {
        let g = exp.scenario.aircraft_goal(k);
        chart
            .draw_series(std::iter::once(PathElement::new(
                circle_points((g[0], g[1]), exp.scenario.goal.radius_m, 64),
                colour(k).mix(0.8).stroke_width(1),
            )))
            .map_err(draw_err)?;
    }
    for path in &ep.flights.intruders {
        let pts: Vec<(f64, f64)> = path.iter().map(|p| (p[0] as f64, p[1] as f64)).collect();
        chart
            .draw_series(std::iter::once(PathElement::new(
                pts,
                BLACK.mix(0.7).stroke_width(2),
            )))
            .map_err(draw_err)?;
    }
    if !ep.flights.intruders.is_empty() {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(0.0, 0.0); 0],
                BLACK,
            )))
            .map_err(draw_err)?
            .label("scripted intruders (black)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    }
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(0.0, 0.0); 0],
            GOAL_GREEN,
        )))
        .map_err(draw_err)?
        .label(format!(
            "+ start, circle: goal region; rings of {half} m every {every} steps"
        ))
        .legend(move |(x, y)| Circle::new((x + 10, y), 6, BLACK.stroke_width(1)));
    Ok(())
}

/// Each pair's closest approach per test episode (one column per pair, the episodes spread
/// across it), the separation standard as a line: points below it are conflict pairs.
pub fn pair_scatter(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    caption: &str,
    pairs: &[PairSummary],
    separation: f64,
) -> Result<(), String> {
    let n = pairs.len().max(1) as f64;
    let hi = pairs
        .iter()
        .flat_map(|p| p.min_separation_m.iter().copied())
        .filter(|d| d.is_finite())
        .fold(separation as f32, f32::max) as f64
        * 1.08;
    let mut chart = ChartBuilder::on(root)
        .caption(caption, (FONT, 24))
        .margin(20)
        .margin_left(28)
        .x_label_area_size(70)
        .y_label_area_size(80)
        .build_cartesian_2d(-0.5..n - 0.5, 0.0..hi)
        .map_err(draw_err)?;
    let labels: Vec<String> = pairs.iter().map(|p| format!("{}–{}", p.a, p.b)).collect();
    chart
        .configure_mesh()
        .light_line_style(BLACK.mix(0.03))
        .x_labels(pairs.len().min(40))
        .x_label_formatter(&|v| {
            let i = v.round();
            if (v - i).abs() < 1e-6 && i >= 0.0 {
                labels.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .y_label_formatter(&|v| format!("{v:.0}"))
        .x_desc("aircraft pair")
        .y_desc("closest approach per test episode (m)")
        .label_style(text(14))
        .axis_desc_style(text(18))
        .draw()
        .map_err(draw_err)?;
    let blue = RGBColor(31, 119, 180);
    let total: usize = pairs.iter().map(|p| p.min_separation_m.len()).sum();
    let below: usize = pairs.iter().map(|p| p.conflict_episodes).sum();
    chart
        .draw_series(pairs.iter().enumerate().flat_map(|(i, p)| {
            let m = p.min_separation_m.len().max(1) as f64;
            p.min_separation_m
                .iter()
                .enumerate()
                .filter(|(_, d)| d.is_finite())
                .map(move |(e, d)| {
                    let x = i as f64 - 0.35 + 0.7 * e as f64 / m;
                    Circle::new((x, *d as f64), 2, blue.filled())
                })
        }))
        .map_err(draw_err)?
        .label(format!(
            "pair minimum per episode ({below} of {total} below {separation} m)"
        ))
        .legend(move |(x, y)| Circle::new((x + 10, y), 4, blue.filled()));
    chart
        .draw_series(LineSeries::new(
            [(-0.5, separation), (n - 0.5, separation)],
            SEP_RED.stroke_width(3),
        ))
        .map_err(draw_err)?
        .label(format!("separation standard {separation} m"))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], SEP_RED.stroke_width(3)));
    legend(&mut chart, SeriesLabelPosition::LowerRight)
}
