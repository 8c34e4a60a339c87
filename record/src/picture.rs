//! Top-down pictures of the road, shared by `tamp render` (episodes from a recording) and
//! live frames of a world (`world_rgb`, the Python environments' `render`).

use tamp_engine::WorldBatch;
use tamp_engine::scenario::Kind;

use super::draw::{self, BLACK_, Canvas, Rgba, WHITE_};
use super::read::LayoutInfo;
use super::scene;

pub(crate) const GRASS: Rgba = Rgba(0.86, 0.9, 0.84, 1.0);

/// World-to-pixel transform: `x0` and `y1` (m) are the left and top edges of the road
/// drawing, `scale` pixels per metre, `margin` and `top` pixels before it.
pub(crate) struct View {
    pub x0: f32,
    pub y1: f32,
    pub scale: f32,
    pub margin: f32,
    pub top: f32,
}

impl View {
    pub fn p(&self, x: f32, y: f32) -> (f32, f32) {
        (
            self.margin + (x - self.x0) * self.scale,
            self.top + (self.y1 - y) * self.scale,
        )
    }
}

pub(crate) fn footprint(l: &LayoutInfo, cx: f32, cy: f32, theta: f32) -> [(f32, f32); 4] {
    let (s, c) = theta.sin_cos();
    let (hl, hw) = (0.5 * l.vehicle_length, 0.5 * l.vehicle_width);
    [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)].map(|(u, v)| (cx + u * c - v * s, cy + u * s + v * c))
}

pub(crate) fn kind_rgba(kind: &str) -> Rgba {
    match kind {
        "ego" => scene::EGO.into(),
        "parked" => scene::PARKED.into(),
        _ => scene::TRAFFIC.into(),
    }
}

pub(crate) fn road_rect(l: &LayoutInfo, road: usize) -> ([f32; 2], [f32; 2]) {
    let (s, lat) = (l.section[road], l.surface_lat[road]);
    if road == 0 {
        (s, lat)
    } else {
        ([-lat[1], -lat[0]], s)
    }
}

pub(crate) fn stop_rect(l: &LayoutInfo, road: usize) -> ([f32; 2], [f32; 2]) {
    let (s, lat) = (l.stop_region[road], l.surface_lat[road]);
    if road == 0 {
        (s, lat)
    } else {
        ([-lat[1], -lat[0]], s)
    }
}

fn box_s(l: &LayoutInfo, road: usize) -> [f32; 2] {
    if road == 0 { l.box_x } else { l.box_y }
}

/// Edge lines, dashed lane dividers (not across the box) and stop lines.
pub(crate) fn markings(c: &dyn Canvas, l: &LayoutInfo, view: &View) -> anyhow::Result<()> {
    let white = Rgba(0.97, 0.97, 0.97, 1.0);
    for road in 0..2 {
        let to_w = |s: f32, lat: f32| if road == 0 { (s, lat) } else { (-lat, s) };
        let (s, lat, bs) = (l.section[road], l.surface_lat[road], box_s(l, road));
        for edge in lat {
            for (a, b) in [(s[0], bs[0]), (bs[1], s[1])] {
                let (p, q) = (to_w(a, edge), to_w(b, edge));
                c.polyline(&[view.p(p.0, p.1), view.p(q.0, q.1)], white, 2)?;
            }
        }
        let mid = 0.5 * (lat[0] + lat[1]);
        let mut a = s[0];
        while a < s[1] {
            let b = (a + 3.0).min(s[1]);
            if !(b > bs[0] && a < bs[1]) {
                let (p, q) = (to_w(a, mid), to_w(b, mid));
                c.polyline(&[view.p(p.0, p.1), view.p(q.0, q.1)], white, 1)?;
            }
            a += 6.0;
        }
        let sr = l.stop_region[road][1];
        let (p, q) = (to_w(sr, lat[0]), to_w(sr, lat[1]));
        c.polyline(&[view.p(p.0, p.1), view.p(q.0, q.1)], white, 3)?;
    }
    Ok(())
}

/// The road surfaces, the stop regions, the intersection box and the markings.
pub(crate) fn road(c: &dyn Canvas, l: &LayoutInfo, view: &View) -> anyhow::Result<()> {
    for road in 0..2 {
        let (x, y) = road_rect(l, road);
        let (a, b) = (view.p(x[0], y[1]), view.p(x[1], y[0]));
        c.rect(a, b, scene::ROAD.into())?;
    }
    for road in 0..2 {
        let (x, y) = stop_rect(l, road);
        c.rect(
            view.p(x[0], y[1]),
            view.p(x[1], y[0]),
            Rgba::from(scene::STOP).with_alpha(0.55),
        )?;
    }
    c.rect(
        view.p(l.box_x[0], l.box_y[1]),
        view.p(l.box_x[1], l.box_y[0]),
        Rgba::from(scene::BOX).with_alpha(0.5),
    )?;
    markings(c, l, view)
}

impl LayoutInfo {
    /// The drawing geometry of a batch's road.
    pub fn of(batch: &WorldBatch) -> LayoutInfo {
        let (p, l) = (batch.params(), &batch.params().layout);
        LayoutInfo {
            dt: p.dt,
            lane_width: l.lane_width,
            box_x: l.box_x,
            box_y: l.box_y,
            section: l.section,
            surface_lat: l.surface_lat,
            stop_region: l.stop_region,
            vehicle_length: 2.0 * l.half_length,
            vehicle_width: 2.0 * l.half_width,
            seed: batch.seed(),
            rules: batch.config().rules.global.clone(),
        }
    }
}

/// Metres of the cross road drawn either side of the main road in a live frame.
const FRAME_CROSS_M: f32 = 15.0;

/// One frame of world `w` now, top down at `scale` pixels per metre: the road, every
/// vehicle's footprint (ego on top) and a line of text (time, speed, how the episode
/// ended). Returns `(height, width, rgb)` with `rgb` row-major `[height, width, 3]`.
pub fn world_rgb(batch: &WorldBatch, w: usize, scale: f32) -> anyhow::Result<(u32, u32, Vec<u8>)> {
    anyhow::ensure!(
        w < batch.len(),
        "world {w} out of range (the batch has {})",
        batch.len()
    );
    anyhow::ensure!(
        scale.is_finite() && (1.0..=50.0).contains(&scale),
        "scale must be in [1, 50] pixels per metre, got {scale}"
    );
    let l = LayoutInfo::of(batch);
    let (rx, _) = road_rect(&l, 0);
    let (xlo, xhi) = (rx[0] - 2.0, rx[1] + 2.0);
    let (ylo, yhi) = (
        l.surface_lat[0][0] - FRAME_CROSS_M,
        l.surface_lat[0][1] + FRAME_CROSS_M,
    );
    let (margin, top) = (4.0, 22.0);
    let width = ((xhi - xlo) * scale + 2.0 * margin).ceil() as u32;
    let height = ((yhi - ylo) * scale + top + margin).ceil() as u32;
    let view = View {
        x0: xlo,
        y1: yhi,
        scale,
        margin,
        top,
    };
    let status = batch.status(w);
    let ego_v = batch.vehicle(w, 0).map_or(0.0, |v| v.v);
    let title = format!(
        "t {:.1} s  v {ego_v:.1} m/s  {}",
        status.tick as f32 * l.dt,
        status.reason.name().replace('_', " ")
    );
    let rgb = draw::rgb((width, height), |c| {
        c.rect((0.0, 0.0), (width as f32, height as f32), GRASS)?;
        road(c, &l, &view)?;
        let mut vehicles: Vec<_> = batch.vehicles(w).collect();
        vehicles.sort_by_key(|v| v.kind == Kind::Ego);
        for v in vehicles {
            let kind = match v.kind {
                Kind::Ego => "ego",
                Kind::Parked => "parked",
                _ => "traffic",
            };
            let base = kind_rgba(kind);
            let pts: Vec<(f32, f32)> = footprint(&l, v.cx, v.cy, v.theta)
                .iter()
                .map(|&(x, y)| view.p(x, y))
                .collect();
            c.polygon(&pts, base)?;
            let mut ring = pts.clone();
            ring.push(pts[0]);
            c.polyline(&ring, BLACK_.with_alpha(0.6), 1)?;
        }
        c.rect((0.0, 0.0), (width as f32, top - 4.0), WHITE_)?;
        c.text(&title, (margin, 4.0), 1.0, BLACK_)
    })?;
    Ok((height, width, rgb))
}
