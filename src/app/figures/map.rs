//! Figures drawn on the airspace: environment maps (paper Fig. 1), heading-arrow fields
//! (Figs. 3–5), demonstration scenarios (Figs. 8, 10) and the frames of animated episodes.

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::canvas::{FONT, arrow_px, circle_points, draw_err, text};
use crate::experiment::Experiment;
use crate::protocol::Episode;
use crate::protocol::episodes::Trajectory;
use crate::sim::scenario::Obstacle;

pub type MapChart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

pub const OBSTACLE_BLUE: RGBColor = RGBColor(70, 120, 220);
pub const OWN_BLUE: RGBColor = RGBColor(25, 80, 200);
pub const GOAL_GREEN: RGBColor = RGBColor(20, 140, 60);
pub const SEP_RED: RGBColor = RGBColor(215, 40, 40);
pub const GREY: RGBColor = RGBColor(150, 150, 150);

/// Data bounds of a map figure: the map, widened to include every trajectory point.
pub fn view_bounds(exp: &Experiment, episodes: &[&Episode]) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1) = (exp.scenario.map.x_m[0], exp.scenario.map.x_m[1]);
    let (mut y0, mut y1) = (exp.scenario.map.y_m[0], exp.scenario.map.y_m[1]);
    for ep in episodes {
        let t = &ep.trajectory;
        for p in t
            .ownship
            .iter()
            .map(|o| [o[0], o[1]])
            .chain(t.intruders.iter().copied())
        {
            x0 = x0.min(p[0] as f64);
            x1 = x1.max(p[0] as f64);
            y0 = y0.min(p[1] as f64);
            y1 = y1.max(p[1] as f64);
        }
    }
    let pad = 0.02 * (x1 - x0).max(y1 - y0);
    ((x0 - pad, x1 + pad), (y0 - pad, y1 + pad))
}

/// Data bounds of [`failures`]: the map for static cases; for intruder cases the ownship
/// tracks, the goal region and a separation's margin around them (intruder tracks run far
/// outside and are cut at the edge).
pub fn failure_bounds(exp: &Experiment, episodes: &[&Episode]) -> ((f64, f64), (f64, f64)) {
    if exp.scenario.intruders.is_empty() {
        return view_bounds(exp, &[]);
    }
    let (g, r) = (exp.scenario.goal.position_m, exp.scenario.goal.radius_m);
    let (mut x0, mut x1, mut y0, mut y1) = (g[0] - r, g[0] + r, g[1] - r, g[1] + r);
    for o in episodes.iter().flat_map(|e| &e.trajectory.ownship) {
        x0 = x0.min(o[0] as f64);
        x1 = x1.max(o[0] as f64);
        y0 = y0.min(o[1] as f64);
        y1 = y1.max(o[1] as f64);
    }
    let pad = exp.scenario.safety.separation_m + 0.03 * (x1 - x0).max(y1 - y0);
    ((x0 - pad, x1 + pad), (y0 - pad, y1 + pad))
}

/// Figure size (px) for an equal-aspect map whose plot area is `plot_w` wide.
pub fn map_size(bounds: ((f64, f64), (f64, f64)), plot_w: u32) -> (u32, u32) {
    let ((x0, x1), (y0, y1)) = bounds;
    let plot_h = (plot_w as f64 * (y1 - y0) / (x1 - x0)).round() as u32;
    (plot_w + 110, plot_h + 120)
}

/// A chart over the map bounds, axes in metres, with the caption.
pub fn map_chart<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    caption: &str,
    bounds: ((f64, f64), (f64, f64)),
) -> Result<MapChart<'a, 'b>, String> {
    let ((x0, x1), (y0, y1)) = bounds;
    let mut chart = ChartBuilder::on(root)
        .caption(caption, (FONT, 24))
        .margin_top(10)
        .margin_right(25)
        .margin_left(12)
        .x_label_area_size(55)
        .y_label_area_size(75)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.08))
        .x_desc("x (m)")
        .y_desc("y (m)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style(text(16))
        .axis_desc_style(text(18))
        .draw()
        .map_err(draw_err)?;
    Ok(chart)
}

/// Obstacles (blue no-passing areas), their separation buffers as red rings when the
/// experiment has a separation standard, and the goal '+' with its region.
pub fn draw_world<'a, 'b: 'a>(
    chart: &mut MapChart<'a, 'b>,
    exp: &Experiment,
    rings: bool,
) -> Result<(), String> {
    let area = OBSTACLE_BLUE.mix(0.85).filled();
    for (k, o) in exp.scenario.obstacles.iter().enumerate() {
        let anno = match o {
            Obstacle::Circle { center_m, radius_m } => chart
                .draw_series(std::iter::once(Polygon::new(
                    circle_points((center_m[0], center_m[1]), *radius_m, 96),
                    area,
                )))
                .map_err(draw_err)?,
            Obstacle::Rectangle { x_m, y_m } => chart
                .draw_series(std::iter::once(Polygon::new(
                    vec![
                        (x_m[0], y_m[0]),
                        (x_m[1], y_m[0]),
                        (x_m[1], y_m[1]),
                        (x_m[0], y_m[1]),
                    ],
                    area,
                )))
                .map_err(draw_err)?,
        };
        if k == 0 {
            anno.label("no-passing area (obstacle)")
                .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 20, y + 6)], area));
        }
    }
    let sep = exp.scenario.safety.separation_m;
    if rings && sep > 0.0 {
        for o in &exp.scenario.obstacles {
            let pts = match o {
                Obstacle::Circle { center_m, radius_m } => {
                    circle_points((center_m[0], center_m[1]), radius_m + sep, 96)
                }
                Obstacle::Rectangle { x_m, y_m } => {
                    let (a, b, c, d) = (x_m[0] - sep, x_m[1] + sep, y_m[0] - sep, y_m[1] + sep);
                    vec![(a, c), (b, c), (b, d), (a, d), (a, c)]
                }
            };
            let anno = chart
                .draw_series(std::iter::once(PathElement::new(
                    pts,
                    SEP_RED.stroke_width(2),
                )))
                .map_err(draw_err)?;
            if std::ptr::eq(o, &exp.scenario.obstacles[0]) {
                anno.label(format!("{sep} m separation requirement"))
                    .legend(|(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], SEP_RED.stroke_width(2))
                    });
            }
        }
    }
    if exp.scenario.is_multi() {
        // Several aircraft: each has its own start and goal ([`super::multi::layout`]).
        return super::multi::layout(chart, exp);
    }
    let g = exp.scenario.goal.position_m;
    chart
        .draw_series(std::iter::once(PathElement::new(
            circle_points((g[0], g[1]), exp.scenario.goal.radius_m, 96),
            GOAL_GREEN.mix(0.7).stroke_width(1),
        )))
        .map_err(draw_err)?;
    plus(
        chart,
        (g[0], g[1]),
        11,
        GOAL_GREEN.stroke_width(3),
        Some("goal (+) and goal region".into()),
    )?;
    Ok(())
}

/// Draws a '+' marker of half-size `r` pixels at a data point, optionally as a legend entry.
pub fn plus<'a, 'b: 'a>(
    chart: &mut MapChart<'a, 'b>,
    p: (f64, f64),
    r: i32,
    style: ShapeStyle,
    label: Option<String>,
) -> Result<(), String> {
    let mark = move |at: (f64, f64)| {
        EmptyElement::at(at)
            + PathElement::new(vec![(-r, 0), (r, 0)], style)
            + PathElement::new(vec![(0, -r), (0, r)], style)
    };
    let anno = chart
        .draw_series(std::iter::once(mark(p)))
        .map_err(draw_err)?;
    if let Some(l) = label {
        anno.label(l).legend(move |(x, y)| {
            EmptyElement::at((x + 10, y))
                + PathElement::new(vec![(-7, 0), (7, 0)], style)
                + PathElement::new(vec![(0, -7), (0, 7)], style)
        });
    }
    Ok(())
}

/// Draws a filled five-pointed '*' star of outer radius `r` pixels at a data point.
pub fn star<'a, 'b: 'a>(
    chart: &mut MapChart<'a, 'b>,
    p: (f64, f64),
    r: f64,
    color: RGBColor,
) -> Result<(), String> {
    let pts: Vec<(i32, i32)> = (0..10)
        .map(|k| {
            let a = std::f64::consts::FRAC_PI_2 + k as f64 * std::f64::consts::PI / 5.0;
            let rr = if k % 2 == 0 { r } else { r * 0.42 };
            (
                (rr * a.cos()).round() as i32,
                (-rr * a.sin()).round() as i32,
            )
        })
        .collect();
    chart
        .draw_series(std::iter::once(
            EmptyElement::at(p) + Polygon::new(pts, color.filled()),
        ))
        .map_err(draw_err)?;
    Ok(())
}

/// The ownship's track of a trajectory, in data coordinates.
fn own_track(tr: &Trajectory) -> Vec<(f64, f64)> {
    tr.ownship
        .iter()
        .map(|o| (o[0] as f64, o[1] as f64))
        .collect()
}

/// Intruder `j`'s track of a trajectory, in data coordinates.
fn intruder_track(tr: &Trajectory, j: usize) -> Vec<(f64, f64)> {
    tr.intruders
        .iter()
        .skip(j)
        .step_by(tr.intruder_count)
        .map(|p| (p[0] as f64, p[1] as f64))
        .collect()
}

/// Pixel coordinates of a data point.
pub fn px(chart: &MapChart<'_, '_>, x: f64, y: f64) -> (i32, i32) {
    chart.backend_coord(&(x, y))
}

/// Paper Figs. 3–5: the 160 test trajectories with the chosen heading as an arrow every
/// `every` steps; failed episodes end in a red ×.
pub fn heading_field(
    chart: &mut MapChart<'_, '_>,
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    episodes: &[Episode],
    every: usize,
) -> Result<(), String> {
    for ep in episodes {
        chart
            .draw_series(std::iter::once(PathElement::new(
                own_track(&ep.trajectory),
                GREY.mix(0.6).stroke_width(1),
            )))
            .map_err(draw_err)?;
    }
    for ep in episodes {
        let own = &ep.trajectory.ownship;
        // The heading chosen at state t is the heading of state t + 1.
        for t in (0..own.len().saturating_sub(1)).step_by(every) {
            let (x, y) = (own[t][0] as f64, own[t][1] as f64);
            let h = own[t + 1][2] as f64;
            let from = px(chart, x, y);
            let to = (
                from.0 + (16.0 * h.cos()) as i32,
                from.1 - (16.0 * h.sin()) as i32,
            );
            arrow_px(root, from, to, 6.0, BLACK, 1)?;
        }
        if !ep.metrics.success
            && let Some(last) = own.last()
        {
            chart
                .draw_series(std::iter::once(Cross::new(
                    (last[0] as f64, last[1] as f64),
                    7,
                    SEP_RED.stroke_width(3),
                )))
                .map_err(draw_err)?;
        }
    }
    Ok(())
}

/// Paper Figs. 8 and 10: aircraft as circles of radius = speed every `every` steps, the
/// step number every `label_every` steps, '+' origin and '*' goal; ownship blue, intruders
/// black.
pub fn demo<'a, 'b: 'a>(
    chart: &mut MapChart<'a, 'b>,
    exp: &Experiment,
    ep: &Episode,
    every: usize,
    label_every: usize,
) -> Result<(), String> {
    let tr = &ep.trajectory;
    let n = tr.intruder_count;
    let track =
        |pts: Vec<(f64, f64)>, c: RGBColor| PathElement::new(pts, c.mix(0.5).stroke_width(1));
    chart
        .draw_series(std::iter::once(track(own_track(tr), OWN_BLUE)))
        .map_err(draw_err)?;
    for j in 0..n {
        chart
            .draw_series(std::iter::once(track(intruder_track(tr, j), BLACK)))
            .map_err(draw_err)?;
    }
    for t in (0..tr.ownship.len()).step_by(every) {
        let o = tr.ownship[t];
        chart
            .draw_series(std::iter::once(PathElement::new(
                circle_points((o[0] as f64, o[1] as f64), (o[3] as f64).max(1.0), 32),
                OWN_BLUE.stroke_width(2),
            )))
            .map_err(draw_err)?;
        for (j, spec) in exp.scenario.intruders.iter().enumerate() {
            let p = tr.intruders[t * n + j];
            chart
                .draw_series(std::iter::once(PathElement::new(
                    circle_points((p[0] as f64, p[1] as f64), spec.speed_mps.max(1.0), 32),
                    BLACK.stroke_width(2),
                )))
                .map_err(draw_err)?;
        }
        if t % label_every == 0 {
            let label = |x: f64, y: f64, c: RGBColor| {
                Text::new(format!("{t}"), (x, y), (FONT, 13).into_font().color(&c))
            };
            let off = (o[3] as f64).max(20.0) + 15.0;
            chart
                .draw_series(std::iter::once(label(
                    o[0] as f64 + off,
                    o[1] as f64 + off,
                    OWN_BLUE,
                )))
                .map_err(draw_err)?;
            for j in 0..n {
                let p = tr.intruders[t * n + j];
                chart
                    .draw_series(std::iter::once(label(
                        p[0] as f64 + 30.0,
                        p[1] as f64 + 30.0,
                        BLACK,
                    )))
                    .map_err(draw_err)?;
            }
        }
    }
    let start = tr.ownship[0];
    plus(
        chart,
        (start[0] as f64, start[1] as f64),
        11,
        OWN_BLUE.stroke_width(3),
        Some(format!(
            "ownship (blue): + origin, * goal, circle every {every} steps, radius = speed"
        )),
    )?;
    for j in 0..n {
        let p = tr.intruders[j];
        plus(
            chart,
            (p[0] as f64, p[1] as f64),
            9,
            BLACK.stroke_width(2),
            None,
        )?;
    }
    let g = exp.scenario.goal.position_m;
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(0.0, 0.0); 0],
            BLACK,
        )))
        .map_err(draw_err)?
        .label(format!(
            "intruders (black), step numbers every {label_every}"
        ))
        .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.stroke_width(2)));
    star(chart, (g[0], g[1]), 13.0, OWN_BLUE)?;
    Ok(())
}

/// Colours of the policies in [`failures`], in order.
const POLICY_COLOURS: [RGBColor; 4] = [
    OWN_BLUE,
    RGBColor(230, 120, 20),
    RGBColor(140, 60, 170),
    RGBColor(20, 150, 150),
];

/// The failed test episodes of several policies, one colour per policy (`label` and its
/// episodes): each ownship track, and a red × where the first conflict step ended — or,
/// without a conflict, where the episode ended (truncated). For intruder cases the
/// intruder nearest there is marked with its separation ring, and its track drawn thin.
pub fn failures<'a, 'b: 'a>(
    chart: &mut MapChart<'a, 'b>,
    exp: &Experiment,
    sets: &[(String, Vec<Episode>)],
) -> Result<(), String> {
    let sep = exp.scenario.safety.separation_m;
    for (k, (label, episodes)) in sets.iter().enumerate() {
        let colour = POLICY_COLOURS[k % POLICY_COLOURS.len()];
        let style = colour.mix(0.85).stroke_width(2);
        // The legend entry, even for a policy without failures.
        chart
            .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
            .map_err(draw_err)?
            .label(format!("{label}: {} failed", episodes.len()))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        for ep in episodes {
            let tr = &ep.trajectory;
            let own = own_track(tr);
            let at = tr
                .conflict
                .iter()
                .position(|&c| c)
                .unwrap_or(own.len().saturating_sub(1));
            let n = tr.intruder_count;
            if n > 0 {
                let row = &tr.intruders[at * n..(at + 1) * n];
                let near = nearest(row, own[at]);
                for j in 0..n {
                    chart
                        .draw_series(std::iter::once(PathElement::new(
                            intruder_track(tr, j),
                            GREY.mix(0.7).stroke_width(1),
                        )))
                        .map_err(draw_err)?;
                }
                let c = (row[near][0] as f64, row[near][1] as f64);
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        circle_points(c, sep, 64),
                        SEP_RED.mix(0.8).stroke_width(1),
                    )))
                    .map_err(draw_err)?;
                chart
                    .draw_series(std::iter::once(Circle::new(c, 4, BLACK.filled())))
                    .map_err(draw_err)?;
            }
            // Segment by segment: a wide polyline's mitred joins spike far out at the
            // position noise's near-reversals.
            chart
                .draw_series(
                    own.windows(2)
                        .map(|w| PathElement::new(vec![w[0], w[1]], style)),
                )
                .map_err(draw_err)?;
            chart
                .draw_series(std::iter::once(Cross::new(
                    own[at],
                    7,
                    SEP_RED.stroke_width(3),
                )))
                .map_err(draw_err)?;
        }
    }
    Ok(())
}

/// Index of the position in `row` nearest to `p`.
fn nearest(row: &[[f32; 2]], p: (f64, f64)) -> usize {
    let d = |q: &[f32; 2]| (q[0] as f64 - p.0).hypot(q[1] as f64 - p.1);
    (0..row.len())
        .min_by(|&a, &b| d(&row[a]).total_cmp(&d(&row[b])))
        .unwrap_or(0)
}
