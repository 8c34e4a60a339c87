//! A small drawing surface over plotters' PNG and SVG backends, in pixel coordinates, with
//! the built-in bitmap font for text. Pictures (`tamp render`, `tamp plot`) draw on a
//! `&dyn Canvas` and `save` picks the backend from the file extension.

use std::path::Path;

use plotters::prelude::*;
use plotters::style::RGBAColor;

use super::font;

/// A colour with alpha in 0..1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rgba(pub f32, pub f32, pub f32, pub f32);

impl Rgba {
    pub fn with_alpha(self, a: f32) -> Rgba {
        Rgba(self.0, self.1, self.2, a)
    }

    /// Blends towards white by `t` in 0..1.
    pub fn lighten(self, t: f32) -> Rgba {
        Rgba(
            self.0 + (1.0 - self.0) * t,
            self.1 + (1.0 - self.1) * t,
            self.2 + (1.0 - self.2) * t,
            self.3,
        )
    }

    fn plotters(self) -> RGBAColor {
        let c = |x: f32| (x.clamp(0.0, 1.0) * 255.0).round() as u8;
        RGBAColor(c(self.0), c(self.1), c(self.2), f64::from(self.3.clamp(0.0, 1.0)))
    }
}

impl From<super::scene::Color> for Rgba {
    fn from(c: super::scene::Color) -> Rgba {
        Rgba(c.r, c.g, c.b, c.a)
    }
}

pub const BLACK_: Rgba = Rgba(0.0, 0.0, 0.0, 1.0);
pub const WHITE_: Rgba = Rgba(1.0, 1.0, 1.0, 1.0);

/// Drawing primitives in pixels (origin top left).
pub trait Canvas {
    fn polygon(&self, pts: &[(f32, f32)], fill: Rgba) -> anyhow::Result<()>;
    fn polyline(&self, pts: &[(f32, f32)], color: Rgba, width: u32) -> anyhow::Result<()>;
    fn circle(&self, c: (f32, f32), r: f32, fill: Rgba) -> anyhow::Result<()>;
    fn ring(&self, c: (f32, f32), r: f32, color: Rgba, width: u32) -> anyhow::Result<()>;
    fn rect(&self, a: (f32, f32), b: (f32, f32), fill: Rgba) -> anyhow::Result<()>;

    /// Text in the bitmap font, top-left corner at `at`, each font pixel `scale` pixels.
    fn text(&self, s: &str, at: (f32, f32), scale: f32, color: Rgba) -> anyhow::Result<()> {
        for (x, y, n) in font::runs(s) {
            let x0 = at.0 + x as f32 * scale;
            let y0 = at.1 + y as f32 * scale;
            self.rect((x0, y0), (x0 + n as f32 * scale, y0 + scale), color)?;
        }
        Ok(())
    }

    /// Text centred on `c`.
    fn text_centred(&self, s: &str, c: (f32, f32), scale: f32, color: Rgba) -> anyhow::Result<()> {
        let w = font::width(s) as f32 * scale;
        let h = font::HEIGHT as f32 * scale;
        self.text(s, (c.0 - 0.5 * w, c.1 - 0.5 * h), scale, color)
    }
}

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing: {e:?}")
}

fn px(p: (f32, f32)) -> (i32, i32) {
    (p.0.round() as i32, p.1.round() as i32)
}

struct Area<'a, DB: DrawingBackend>(&'a DrawingArea<DB, plotters::coord::Shift>);

impl<DB: DrawingBackend> Canvas for Area<'_, DB> {
    fn polygon(&self, pts: &[(f32, f32)], fill: Rgba) -> anyhow::Result<()> {
        let pts: Vec<(i32, i32)> = pts.iter().map(|&p| px(p)).collect();
        self.0
            .draw(&Polygon::new(pts, fill.plotters().filled()))
            .map_err(err)
    }

    fn polyline(&self, pts: &[(f32, f32)], color: Rgba, width: u32) -> anyhow::Result<()> {
        let pts: Vec<(i32, i32)> = pts.iter().map(|&p| px(p)).collect();
        self.0
            .draw(&PathElement::new(pts, color.plotters().stroke_width(width)))
            .map_err(err)
    }

    fn circle(&self, c: (f32, f32), r: f32, fill: Rgba) -> anyhow::Result<()> {
        self.0
            .draw(&Circle::new(px(c), r.round() as i32, fill.plotters().filled()))
            .map_err(err)
    }

    fn ring(&self, c: (f32, f32), r: f32, color: Rgba, width: u32) -> anyhow::Result<()> {
        self.0
            .draw(&Circle::new(
                px(c),
                r.round() as i32,
                color.plotters().stroke_width(width),
            ))
            .map_err(err)
    }

    fn rect(&self, a: (f32, f32), b: (f32, f32), fill: Rgba) -> anyhow::Result<()> {
        self.0
            .draw(&Rectangle::new([px(a), px(b)], fill.plotters().filled()))
            .map_err(err)
    }
}

/// Whether `tamp` can write a picture to `path` (by extension: png or svg).
pub fn supported(path: &Path) -> bool {
    matches!(
        path.extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref(),
        Some("png" | "svg")
    )
}

/// Draws a `size` picture with `f` on a white background into memory: `[height, width, 3]`
/// RGB bytes, row-major.
pub fn rgb(size: (u32, u32), f: impl FnOnce(&dyn Canvas) -> anyhow::Result<()>) -> anyhow::Result<Vec<u8>> {
    let mut buf = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        f(&Area(&root))?;
        root.present().map_err(err)?;
    }
    Ok(buf)
}

/// Draws a `size` picture with `f` on a white background and writes it to `path` (PNG or SVG
/// by extension).
pub fn save(
    path: &Path,
    size: (u32, u32),
    f: impl FnOnce(&dyn Canvas) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("svg") => {
            let root = SVGBackend::new(path, size).into_drawing_area();
            root.fill(&WHITE).map_err(err)?;
            f(&Area(&root))?;
            root.present()
                .map_err(|e| anyhow::anyhow!("{}: writing: {e:?}", path.display()))
        }
        Some("png") => {
            let root = BitMapBackend::new(path, size).into_drawing_area();
            root.fill(&WHITE).map_err(err)?;
            f(&Area(&root))?;
            root.present()
                .map_err(|e| anyhow::anyhow!("{}: writing: {e:?}", path.display()))
        }
        _ => anyhow::bail!("{}: the picture must end in .png or .svg", path.display()),
    }
}
