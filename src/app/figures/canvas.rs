//! Headless drawing: plotters on an RGB buffer, the DejaVu Sans font embedded (no system
//! fonts needed), PNG encoding with the image crate, written atomically.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::app::output::atomic_write;
use crate::error::{Error, Result};

/// The font family name every figure uses.
pub const FONT: &str = "sans-serif";

/// Registers the embedded DejaVu Sans once per process.
pub fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded font is valid TrueType; a failure here would be a build defect.
        let ok = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular())
            .is_ok()
            && plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans::bold()).is_ok();
        assert!(ok, "embedded DejaVu Sans failed to load");
    });
}

/// A drawing error of plotters, as text.
pub fn draw_err<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// Draws into a `w × h` RGB image with `draw`, returns the pixels.
pub fn render_rgb(
    w: u32,
    h: u32,
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> std::result::Result<(), String>,
) -> std::result::Result<Vec<u8>, String> {
    register_fonts();
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        draw(&root)?;
        root.present().map_err(draw_err)?;
    }
    Ok(buf)
}

/// Renders and writes a PNG figure.
pub fn save_png(
    path: &Path,
    w: u32,
    h: u32,
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> std::result::Result<(), String>,
) -> Result<()> {
    let fail = |m: String| Error::Runtime(format!("figure {}: {m}", path.display()));
    let buf = render_rgb(w, h, draw).map_err(fail)?;
    let img = image::RgbImage::from_raw(w, h, buf).ok_or_else(|| fail("buffer size".into()))?;
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| fail(e.to_string()))?;
    atomic_write(path, &png)
}

/// Text style helper.
pub fn text(size: u32) -> TextStyle<'static> {
    (FONT, size).into_font().color(&BLACK)
}

/// Draws an arrow from `from` to `to` (backend pixel coordinates) with an undistorted head.
pub fn arrow_px(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    from: (i32, i32),
    to: (i32, i32),
    head: f64,
    color: RGBColor,
    width: u32,
) -> std::result::Result<(), String> {
    let (dx, dy) = ((to.0 - from.0) as f64, (to.1 - from.1) as f64);
    let len = (dx * dx + dy * dy).sqrt();
    if len < 1e-6 {
        return Ok(());
    }
    let (ux, uy) = (dx / len, dy / len);
    let base = (to.0 as f64 - ux * head, to.1 as f64 - uy * head);
    let (px, py) = (-uy * head * 0.45, ux * head * 0.45);
    root.draw(&PathElement::new(
        vec![from, (base.0 as i32, base.1 as i32)],
        color.stroke_width(width),
    ))
    .map_err(draw_err)?;
    root.draw(&Polygon::new(
        vec![
            to,
            ((base.0 + px) as i32, (base.1 + py) as i32),
            ((base.0 - px) as i32, (base.1 - py) as i32),
        ],
        color.filled(),
    ))
    .map_err(draw_err)
}

/// Points of a circle in data coordinates (for data-radius discs and rings).
pub fn circle_points(c: (f64, f64), r: f64, n: usize) -> Vec<(f64, f64)> {
    (0..=n)
        .map(|k| {
            let a = k as f64 / n as f64 * std::f64::consts::TAU;
            (c.0 + r * a.cos(), c.1 + r * a.sin())
        })
        .collect()
}
