//! Animated GIFs of one episode (the README's and each case's `anim_<experiment>.gif`).

use std::path::Path;

use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, RgbaImage};
use plotters::prelude::*;

use crate::app::figures::canvas::{self, FONT, draw_err};
use crate::app::figures::map;
use crate::app::output::atomic_write;
use crate::error::{Error, Result};
use crate::experiment::Experiment;
use crate::protocol::Episode;

/// An animated GIF of one episode: at most ~80 frames (one every 3 steps or more), 80 ms
/// per frame, the last held 1.5 s.
pub fn animate(path: &Path, exp: &Experiment, ep: &Episode) -> Result<()> {
    let fail = |m: String| Error::Runtime(format!("animation {}: {m}", path.display()));
    let b = map::view_bounds(exp, &[ep]);
    let (w, h) = map::map_size(b, 380);
    let tr = &ep.trajectory;
    let n = tr.intruder_count;
    let span = (b.0.1 - b.0.0).max(b.1.1 - b.1.0);
    // Aircraft drawn at least 1 % of the view wide so they stay visible in a small GIF.
    let body = |speed: f64| speed.max(0.01 * span);
    let mut frames = Vec::new();
    let steps = tr.ownship.len();
    let stride = (steps / 80).max(3);
    for t in (0..steps).step_by(stride).chain(std::iter::once(steps - 1)) {
        let rgb = canvas::render_rgb(w, h, |root| {
            let caption = format!(
                "{}  t = {} s",
                exp.scenario.name,
                t as f64 * exp.scenario.dynamics.dt_s
            );
            let mut chart = map::map_chart(root, &caption, b)?;
            map::draw_world(&mut chart, exp, true)?;
            let own: Vec<(f64, f64)> = tr.ownship[..=t]
                .iter()
                .map(|o| (o[0] as f64, o[1] as f64))
                .collect();
            chart
                .draw_series(std::iter::once(PathElement::new(
                    own,
                    map::OWN_BLUE.stroke_width(2),
                )))
                .map_err(draw_err)?;
            let o = tr.ownship[t];
            let color = if tr.conflict[t] {
                map::SEP_RED
            } else {
                map::OWN_BLUE
            };
            chart
                .draw_series(std::iter::once(Polygon::new(
                    canvas::circle_points((o[0] as f64, o[1] as f64), body(o[3] as f64), 24),
                    color.filled(),
                )))
                .map_err(draw_err)?;
            for (j, spec) in exp.scenario.intruders.iter().enumerate() {
                let trail: Vec<(f64, f64)> = (0..=t)
                    .map(|k| tr.intruders[k * n + j])
                    .map(|p| (p[0] as f64, p[1] as f64))
                    .collect();
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        trail,
                        BLACK.mix(0.4).stroke_width(1),
                    )))
                    .map_err(draw_err)?;
                let p = tr.intruders[t * n + j];
                chart
                    .draw_series(std::iter::once(Polygon::new(
                        canvas::circle_points((p[0] as f64, p[1] as f64), body(spec.speed_mps), 24),
                        BLACK.filled(),
                    )))
                    .map_err(draw_err)?;
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        canvas::circle_points(
                            (p[0] as f64, p[1] as f64),
                            exp.scenario.safety.separation_m,
                            48,
                        ),
                        BLACK.mix(0.5).stroke_width(1),
                    )))
                    .map_err(draw_err)?;
            }
            chart
                .draw_series(std::iter::once(Text::new(
                    format!("separation {:.0} m", tr.separation[t].min(99_999.0)),
                    (b.0.0 + 0.03 * span, b.1.0 + 0.03 * span),
                    (FONT, 14).into_font(),
                )))
                .map_err(draw_err)?;
            Ok(())
        })
        .map_err(fail)?;
        let mut rgba = RgbaImage::new(w, h);
        for (px, c) in rgba.pixels_mut().zip(rgb.chunks_exact(3)) {
            *px = image::Rgba([c[0], c[1], c[2], 255]);
        }
        let delay = if t + 1 == steps { 1500 } else { 80 };
        frames.push(Frame::from_parts(
            rgba,
            0,
            0,
            Delay::from_numer_denom_ms(delay, 1),
        ));
    }
    let mut gif = Vec::new();
    {
        let mut enc = GifEncoder::new_with_speed(&mut gif, 20);
        enc.set_repeat(Repeat::Infinite)
            .map_err(|e| fail(e.to_string()))?;
        enc.encode_frames(frames).map_err(|e| fail(e.to_string()))?;
    }
    atomic_write(path, &gif)
}
