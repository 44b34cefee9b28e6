//! Animated GIFs of one episode (the README's and each case's `anim_<experiment>.gif`).

use std::path::Path;

use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, RgbaImage};

use crate::app::figures::frame::{self, Frame, IntruderFrame};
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
    let tr = &ep.trajectory;
    let n = tr.intruder_count;
    let point = |p: [f32; 2]| (p[0] as f64, p[1] as f64);
    let mut frames = Vec::new();
    let steps = tr.ownship.len();
    let stride = (steps / 80).max(3);
    for t in (0..steps).step_by(stride).chain(std::iter::once(steps - 1)) {
        let o = tr.ownship[t];
        let frame = Frame {
            caption: format!(
                "{}  t = {} s",
                exp.scenario.name,
                t as f64 * exp.scenario.dynamics.dt_s
            ),
            own_trail: tr.ownship[..=t]
                .iter()
                .map(|o| (o[0] as f64, o[1] as f64))
                .collect(),
            own: (o[0] as f64, o[1] as f64),
            own_speed_mps: o[3] as f64,
            conflict: tr.conflict[t],
            intruders: exp
                .scenario
                .intruders
                .iter()
                .enumerate()
                .map(|(j, spec)| IntruderFrame {
                    trail: (0..=t).map(|k| point(tr.intruders[k * n + j])).collect(),
                    position: point(tr.intruders[t * n + j]),
                    speed_mps: spec.speed_mps,
                })
                .collect(),
            separation_m: tr.separation[t] as f64,
        };
        let (w, h, rgb) = frame::render(exp, &frame, b, 380).map_err(fail)?;
        let mut rgba = RgbaImage::new(w, h);
        for (px, c) in rgba.pixels_mut().zip(rgb.chunks_exact(3)) {
            *px = image::Rgba([c[0], c[1], c[2], 255]);
        }
        let delay = if t + 1 == steps { 1500 } else { 80 };
        frames.push(image::Frame::from_parts(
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
