//! One frame of a flight — the airspace, every aircraft's track so far, the aircraft where
//! they are and the intruders' separation rings — drawn by the figures' own map code: the
//! frames of the episode GIFs and of the Python binding's `render_mode="rgb_array"`.

use plotters::prelude::*;

use crate::app::figures::canvas::{self, FONT, draw_err};
use crate::app::figures::map;
use crate::experiment::Experiment;

/// One intruder in a frame.
#[derive(Debug, Clone)]
pub struct IntruderFrame {
    /// Its track so far (m).
    pub trail: Vec<(f64, f64)>,
    /// Where it is (m).
    pub position: (f64, f64),
    /// Its speed (m/s): the drawn body's radius.
    pub speed_mps: f64,
}

/// What a frame shows.
#[derive(Debug, Clone)]
pub struct Frame {
    /// The caption (experiment and time).
    pub caption: String,
    /// The ownship's track so far (m).
    pub own_trail: Vec<(f64, f64)>,
    /// Where the ownship is (m).
    pub own: (f64, f64),
    /// Its speed (m/s): the drawn body's radius.
    pub own_speed_mps: f64,
    /// The ownship is in conflict (drawn red).
    pub conflict: bool,
    /// Every intruder.
    pub intruders: Vec<IntruderFrame>,
    /// Distance to the nearest hazard now (m), written in a corner.
    pub separation_m: f64,
}

/// Renders `frame` of `exp` over the view `bounds`, `plot_w` pixels wide: the RGB pixels,
/// row-major, and the image's width and height.
pub fn render(
    exp: &Experiment,
    frame: &Frame,
    bounds: ((f64, f64), (f64, f64)),
    plot_w: u32,
) -> Result<(u32, u32, Vec<u8>), String> {
    let (w, h) = map::map_size(bounds, plot_w);
    let span = (bounds.0.1 - bounds.0.0).max(bounds.1.1 - bounds.1.0);
    // Aircraft drawn at least 1 % of the view wide so they stay visible in a small image.
    let body = |speed: f64| speed.max(0.01 * span);
    let rgb = canvas::render_rgb(w, h, |root| {
        let mut chart = map::map_chart(root, &frame.caption, bounds)?;
        map::draw_world(&mut chart, exp, true)?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                frame.own_trail.clone(),
                map::OWN_BLUE.stroke_width(2),
            )))
            .map_err(draw_err)?;
        let color = if frame.conflict {
            map::SEP_RED
        } else {
            map::OWN_BLUE
        };
        chart
            .draw_series(std::iter::once(Polygon::new(
                canvas::circle_points(frame.own, body(frame.own_speed_mps), 24),
                color.filled(),
            )))
            .map_err(draw_err)?;
        for i in &frame.intruders {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    i.trail.clone(),
                    BLACK.mix(0.4).stroke_width(1),
                )))
                .map_err(draw_err)?;
            chart
                .draw_series(std::iter::once(Polygon::new(
                    canvas::circle_points(i.position, body(i.speed_mps), 24),
                    BLACK.filled(),
                )))
                .map_err(draw_err)?;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    canvas::circle_points(i.position, exp.scenario.safety.separation_m, 48),
                    BLACK.mix(0.5).stroke_width(1),
                )))
                .map_err(draw_err)?;
        }
        chart
            .draw_series(std::iter::once(Text::new(
                format!("separation {:.0} m", frame.separation_m.min(99_999.0)),
                (bounds.0.0 + 0.03 * span, bounds.1.0 + 0.03 * span),
                (FONT, 14).into_font(),
            )))
            .map_err(draw_err)?;
        Ok(())
    })?;
    Ok((w, h, rgb))
}
