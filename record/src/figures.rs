//! Figures: from a recording (`tamp render`), the episode top down (the paper's Figure 2) and a
//! planning step's search tree (its Figure 3); from training curves (`tamp plot curves`), the
//! learning curves.

use std::path::Path;

use crate::draw::{self, BLACK_, Rgba, WHITE_};
use crate::picture::{self, GRASS, View, footprint, kind_rgba, road_rect};
use crate::{Recording, TreeRecord, scene};

/// The paper's Figure 2 from a recording: the episode top down, each vehicle's footprint every
/// `every` seconds in fading colour, trajectories, time labels, the last planned path and a
/// collision marker, at `scale` pixels per metre, written to `out` (PNG or SVG).
pub fn episode(rec: &Recording, every: f32, scale: f32, out: &Path) -> anyhow::Result<()> {
    let l = &rec.layout;
    let (rx, _) = road_rect(l, 0);
    let (cxr, cyr) = road_rect(l, 1);
    // Frame: the main road's section; vertically the main road plus whatever the vehicles
    // used of the cross road, at least 15 m either side.
    let (mut ylo, mut yhi) = (l.surface_lat[0][0] - 15.0, l.surface_lat[0][1] + 15.0);
    for fr in &rec.frames {
        for v in &fr.vehicles {
            ylo = ylo.min(v.cy - 4.0);
            yhi = yhi.max(v.cy + 4.0);
        }
    }
    let ylo = ylo.max(cyr[0]);
    let yhi = yhi.min(cyr[1]);
    let (xlo, xhi) = (rx[0].min(cxr[0]) - 2.0, rx[1].max(cxr[1]) + 2.0);
    let margin = 20.0;
    let top = 44.0;
    let w = ((xhi - xlo) * scale + 2.0 * margin).ceil() as u32;
    let h = ((yhi - ylo) * scale + top + 40.0).ceil() as u32;
    let view = View {
        x0: xlo,
        y1: yhi,
        scale,
        margin,
        top,
    };
    let dt = l.dt.max(1e-3);
    let last = rec.frames.last().expect("frames checked non-empty");
    let ego_last = rec.ego.last();
    let reason = ego_last
        .and_then(|e| e["reason"].as_str())
        .unwrap_or("running")
        .to_string();
    let t_end = last.time_ns as f64 * 1e-9;
    let title = {
        let mut parts = Vec::new();
        if let Some(s) = rec.info.get("scenario") {
            parts.push(s.clone());
        }
        if let Some(s) = rec.info.get("seed") {
            parts.push(format!("seed {s}"));
        }
        if let Some(s) = rec.info.get("world") {
            parts.push(format!("world {s}"));
        }
        parts.push(format!("t {t_end:.1} s"));
        parts.push(reason.replace('_', " "));
        parts.join("  ")
    };
    draw::save(out, (w, h), |c| {
        c.rect((0.0, 0.0), (w as f32, h as f32), GRASS)?;
        picture::road(c, l, &view)?;

        // Footprints every `every` seconds, fading in with time; others first, the ego on top.
        let stride = ((every / dt).round() as usize).max(1);
        let mut picks: Vec<usize> = (0..rec.frames.len()).step_by(stride).collect();
        if picks.last() != Some(&(rec.frames.len() - 1)) {
            picks.push(rec.frames.len() - 1);
        }
        let n = picks.len().max(2) as f32 - 1.0;
        for ego_pass in [false, true] {
            for (i, &fi) in picks.iter().enumerate() {
                let age = i as f32 / n; // 0 first, 1 last
                for v in &rec.frames[fi].vehicles {
                    if (v.kind == "ego") != ego_pass {
                        continue;
                    }
                    let base = kind_rgba(&v.kind);
                    let fill = base.lighten(0.75 * (1.0 - age)).with_alpha(0.35 + 0.6 * age);
                    let pts: Vec<(f32, f32)> = footprint(l, v.cx, v.cy, v.theta)
                        .iter()
                        .map(|&(x, y)| view.p(x, y))
                        .collect();
                    c.polygon(&pts, fill)?;
                    let mut ring = pts.clone();
                    ring.push(pts[0]);
                    c.polyline(&ring, base.lighten(0.5 * (1.0 - age)), 1)?;
                }
            }
            // Each vehicle's centre trajectory.
            let mut slots: Vec<(usize, String)> = rec
                .frames
                .iter()
                .flat_map(|f| f.vehicles.iter().map(|v| (v.slot, v.kind.clone())))
                .collect();
            slots.sort();
            slots.dedup();
            for (slot, kind) in slots {
                if (kind == "ego") != ego_pass {
                    continue;
                }
                let pts: Vec<(f32, f32)> = rec
                    .frames
                    .iter()
                    .filter_map(|f| f.vehicles.iter().find(|v| v.slot == slot))
                    .map(|v| view.p(v.cx, v.cy))
                    .collect();
                if pts.len() > 1 {
                    c.polyline(
                        &pts,
                        kind_rgba(&kind).with_alpha(0.9),
                        if kind == "ego" { 2 } else { 1 },
                    )?;
                }
            }
        }
        // Time labels at the ego's footprints, skipping those that would overlap the last one
        // drawn (a stopped ego stays in one place for many seconds).
        let mut last_label: Option<(f32, f32)> = None;
        for &fi in &picks {
            if let Some(v) = rec.frames[fi].vehicles.iter().find(|v| v.kind == "ego") {
                let t = rec.frames[fi].time_ns as f64 * 1e-9;
                let (x, y) = view.p(v.cx, v.cy + 0.5 * l.vehicle_width + 1.6);
                if last_label.is_some_and(|(lx, ly)| (x - lx).abs() < 24.0 && (y - ly).abs() < 12.0) {
                    continue;
                }
                c.text_centred(&format!("{t:.0}"), (x, y), 1.0, BLACK_)?;
                last_label = Some((x, y));
            }
        }
        // The last planned path, if any.
        if let Some(p) = &last.planned_path {
            let pts: Vec<(f32, f32)> = p.iter().map(|&(x, y)| view.p(x, y)).collect();
            c.polyline(&pts, scene::PATH.into(), 3)?;
        }
        // Collision marker.
        if reason == "collision"
            && let Some(v) = last.vehicles.iter().find(|v| v.kind == "ego")
        {
            let (x, y) = view.p(v.cx, v.cy);
            let r = 1.6 * l.vehicle_length * 0.5 * scale;
            c.ring((x, y), r, Rgba(0.85, 0.0, 0.0, 1.0), 2)?;
        }
        // Title and legend.
        c.rect((0.0, 0.0), (w as f32, top - 8.0), WHITE_)?;
        c.text(&title, (margin, 10.0), 2.0, BLACK_)?;
        let mut x = margin;
        let y = h as f32 - 26.0;
        c.rect((0.0, y - 8.0), (w as f32, h as f32), WHITE_)?;
        for (name, col) in [
            ("ego", Rgba::from(scene::EGO)),
            ("traffic", scene::TRAFFIC.into()),
            ("parked", scene::PARKED.into()),
            ("stop region", Rgba::from(scene::STOP).with_alpha(0.55)),
            ("intersection", Rgba::from(scene::BOX).with_alpha(0.5)),
        ] {
            c.rect((x, y), (x + 14.0, y + 14.0), col)?;
            c.text(name, (x + 20.0, y), 2.0, BLACK_)?;
            x += 20.0 + crate::font::width(name) as f32 * 2.0 + 24.0;
        }
        let note = format!("footprints every {:.1} s, labels in s", every);
        c.text(&note, (x, y + 3.0), 1.0, BLACK_)?;
        Ok(())
    })
}

/// The letter drawn for an option (Finish is E, for "end", so it differs from Follow).
pub fn option_letter(option: &str) -> String {
    match option.to_ascii_lowercase().as_str() {
        "default" => "D".into(),
        "follow" => "F".into(),
        "pass" => "P".into(),
        "stop" => "S".into(),
        "wait" => "W".into(),
        "left" => "L".into(),
        "right" => "R".into(),
        "finish" => "E".into(),
        "root" | "" => "*".into(),
        other => other.chars().take(2).collect::<String>().to_ascii_uppercase(),
    }
}

/// Success, failure, or neither, for a terminal cause.
fn terminal_class(cause: &str) -> Option<bool> {
    match cause.to_ascii_lowercase().as_str() {
        "goal" | "success" | "succeeded" | "done" | "exit" | "option_goal" => Some(true),
        "collision" | "violation" | "off_road" | "offroad" | "timeout" | "failure" | "failed" | "fail" => {
            Some(false)
        }
        _ => None,
    }
}

/// The paper's Figure 3: planning step `step`'s search tree (`time_s` into the episode), each
/// node's option, visits and value, terminal nodes marked, the chosen path highlighted,
/// written to `out` (PNG or SVG).
pub fn tree(step: usize, time_s: f64, tree: &TreeRecord, out: &Path) -> anyhow::Result<()> {
    let n = tree.nodes.len();
    let mut children = vec![Vec::new(); n];
    let mut roots = Vec::new();
    for (i, node) in tree.nodes.iter().enumerate() {
        match node.parent {
            Some(p) if p < n && p != i => children[p].push(i),
            _ => roots.push(i),
        }
    }
    // Tidy layout: leaves get consecutive columns in depth-first order, parents centre over
    // their children; depth gives the row. Iterative, so deep trees cannot overflow a stack.
    let mut x = vec![0.0f32; n];
    let mut depth = vec![0usize; n];
    let mut placed = vec![false; n];
    let mut next_col = 0.0f32;
    for &r in &roots {
        let mut stack = vec![(r, false)];
        while let Some((i, expanded)) = stack.pop() {
            if placed[i] {
                continue;
            }
            if expanded || children[i].is_empty() {
                let ch: Vec<usize> = children[i].iter().copied().filter(|&k| placed[k]).collect();
                x[i] = if ch.is_empty() {
                    next_col += 1.0;
                    next_col - 1.0
                } else {
                    0.5 * (x[ch[0]] + x[ch[ch.len() - 1]])
                };
                placed[i] = true;
            } else {
                stack.push((i, true));
                for &k in children[i].iter().rev() {
                    if !placed[k] {
                        depth[k] = depth[i] + 1;
                        stack.push((k, false));
                    }
                }
            }
        }
    }
    let max_depth = depth.iter().copied().max().unwrap_or(0);
    let (dx, dy, r) = (30.0f32, 64.0f32, 11.0f32);
    let (margin, top) = (30.0f32, 60.0f32);
    // Wide enough for the tree, the title and the legend.
    let w = (next_col.max(1.0) * dx + 2.0 * margin).max(760.0).ceil() as u32;
    let h = ((max_depth as f32) * dy + top + 2.0 * margin + 30.0).ceil() as u32;
    let pos = |i: usize| (margin + 0.5 * dx + x[i] * dx, top + r + depth[i] as f32 * dy);
    let on_path: Vec<bool> = (0..n).map(|i| tree.chosen_path.contains(&i)).collect();
    let blue = Rgba(0.1, 0.35, 0.9, 1.0);
    let grey = Rgba(0.55, 0.55, 0.55, 1.0);
    draw::save(out, (w, h), |c| {
        let title = format!("planning step {step}  t {time_s:.1} s  {n} nodes");
        c.text(&title, (margin, 14.0), 2.0, BLACK_)?;
        for i in 0..n {
            if let Some(p) = tree.nodes[i].parent.filter(|&p| p < n && p != i) {
                let chosen = on_path[i] && on_path[p];
                c.polyline(
                    &[pos(p), pos(i)],
                    if chosen { blue } else { grey },
                    if chosen { 3 } else { 1 },
                )?;
            }
        }
        for (i, node) in tree.nodes.iter().enumerate() {
            let leaf = children[i].is_empty();
            let fill = match node.terminal.as_deref().map(terminal_class) {
                Some(Some(true)) => Rgba(0.2, 0.75, 0.3, 1.0),
                Some(Some(false)) => Rgba(0.88, 0.2, 0.2, 1.0),
                Some(None) => Rgba(0.95, 0.75, 0.25, 1.0),
                None if leaf => Rgba(0.92, 0.92, 0.92, 1.0),
                None => WHITE_,
            };
            let p = pos(i);
            c.circle(p, r, fill)?;
            c.ring(
                p,
                r,
                if on_path[i] {
                    blue
                } else {
                    Rgba(0.25, 0.25, 0.25, 1.0)
                },
                if on_path[i] { 3 } else { 1 },
            )?;
            let label = if node.parent.is_none() {
                "*".to_string()
            } else {
                option_letter(&node.option)
            };
            c.text_centred(&label, p, 2.0, BLACK_)?;
            c.text_centred(&node.visits.to_string(), (p.0, p.1 + r + 7.0), 1.0, grey)?;
        }
        // Legend.
        let y = h as f32 - 28.0;
        let mut lx = margin;
        for (name, col) in [
            ("success", Rgba(0.2, 0.75, 0.3, 1.0)),
            ("failure", Rgba(0.88, 0.2, 0.2, 1.0)),
            ("other end", Rgba(0.95, 0.75, 0.25, 1.0)),
            ("open", Rgba(0.92, 0.92, 0.92, 1.0)),
        ] {
            c.circle((lx + 7.0, y + 7.0), 7.0, col)?;
            c.ring((lx + 7.0, y + 7.0), 7.0, Rgba(0.25, 0.25, 0.25, 1.0), 1)?;
            c.text(name, (lx + 20.0, y), 2.0, BLACK_)?;
            lx += 20.0 + crate::font::width(name) as f32 * 2.0 + 20.0;
        }
        c.polyline(&[(lx, y + 7.0), (lx + 24.0, y + 7.0)], blue, 3)?;
        c.text("chosen", (lx + 30.0, y), 2.0, BLACK_)?;
        Ok(())
    })
}

/// One CSV file: its columns (after `step`) and rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Curves {
    pub name: String,
    pub columns: Vec<String>,
    pub step: Vec<f64>,
    /// `values[c][row]`; unparsable cells are NaN.
    pub values: Vec<Vec<f64>>,
}

/// Columns the curves figure leaves out (counters, not learning signals).
const SKIP: [&str; 2] = ["updates", "episodes"];

/// Learning curves: one row of panels per CSV (`Curves`), one panel per column but the
/// counters, each against `step`, written to `out` (PNG or SVG).
pub fn curves(sets: &[Curves], out: &Path) -> anyhow::Result<()> {
    let panels: Vec<Vec<usize>> = sets
        .iter()
        .map(|s| {
            (0..s.columns.len())
                .filter(|&c| !SKIP.contains(&s.columns[c].as_str()))
                .collect()
        })
        .collect();
    let ncols = panels.iter().map(Vec::len).max().unwrap_or(1).max(1);
    let (pw, ph) = (380.0f32, 230.0f32);
    let w = (ncols as f32 * pw) as u32;
    let h = (sets.len() as f32 * ph) as u32;
    let line = Rgba(0.12, 0.42, 0.95, 1.0);
    let frame = Rgba(0.3, 0.3, 0.3, 1.0);
    let grid = Rgba(0.88, 0.88, 0.88, 1.0);
    draw::save(out, (w, h), |c| {
        for (row, set) in sets.iter().enumerate() {
            for (k, &col) in panels[row].iter().enumerate() {
                let (ox, oy) = (k as f32 * pw, row as f32 * ph);
                let (l, t, r, b) = (ox + 64.0, oy + 30.0, ox + pw - 16.0, oy + ph - 34.0);
                c.text(
                    &format!("{}: {}", set.name, set.columns[col]),
                    (ox + 10.0, oy + 8.0),
                    2.0,
                    BLACK_,
                )?;
                let pts: Vec<(f64, f64)> = set
                    .step
                    .iter()
                    .zip(&set.values[col])
                    .filter(|(s, v)| s.is_finite() && v.is_finite())
                    .map(|(&s, &v)| (s, v))
                    .collect();
                for q in 1..4 {
                    let y = t + (b - t) * q as f32 / 4.0;
                    c.polyline(&[(l, y), (r, y)], grid, 1)?;
                }
                c.polyline(&[(l, t), (r, t), (r, b), (l, b), (l, t)], frame, 1)?;
                if pts.is_empty() {
                    c.text_centred("no data", (0.5 * (l + r), 0.5 * (t + b)), 2.0, frame)?;
                    continue;
                }
                let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
                let (mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY);
                for &(x, y) in &pts {
                    x0 = x0.min(x);
                    x1 = x1.max(x);
                    y0 = y0.min(y);
                    y1 = y1.max(y);
                }
                if x1 <= x0 {
                    x1 = x0 + 1.0;
                }
                if y1 <= y0 {
                    let pad = y0.abs().max(1.0) * 0.05;
                    y0 -= pad;
                    y1 += pad;
                }
                let map = |x: f64, y: f64| {
                    (
                        l + ((x - x0) / (x1 - x0)) as f32 * (r - l),
                        b - ((y - y0) / (y1 - y0)) as f32 * (b - t),
                    )
                };
                let poly: Vec<(f32, f32)> = pts.iter().map(|&(x, y)| map(x, y)).collect();
                if poly.len() == 1 {
                    c.circle(poly[0], 3.0, line)?;
                } else {
                    c.polyline(&poly, line, 2)?;
                }
                let ytop = fmt_num(y1);
                let ybot = fmt_num(y0);
                c.text(
                    &ytop,
                    (l - 6.0 - crate::font::width(&ytop) as f32, t),
                    1.0,
                    BLACK_,
                )?;
                c.text(
                    &ybot,
                    (l - 6.0 - crate::font::width(&ybot) as f32, b - 7.0),
                    1.0,
                    BLACK_,
                )?;
                c.text(&fmt_num(x0), (l, b + 6.0), 1.0, BLACK_)?;
                let xr = fmt_num(x1);
                c.text(&xr, (r - crate::font::width(&xr) as f32, b + 6.0), 1.0, BLACK_)?;
                c.text_centred("step", (0.5 * (l + r), b + 20.0), 1.0, frame)?;
            }
        }
        Ok(())
    })
}

fn fmt_num(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".into()
    } else if !(1e-2..1e4).contains(&a) {
        format!("{v:.1e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}
