//! `foxglove.SceneUpdate` messages (the official JSON schema in `SceneUpdate.json`), built from
//! the world's geometry and vehicles.
//!
//! Only the fields the schema defines are written; every primitive list is present (empty when
//! unused) so readers that do not fill defaults see complete entities.

use serde::Serialize;
use tamp_engine::layout::Layout;
use tamp_engine::world::VehicleView;
use tamp_engine::{Kind, SLOTS};

use super::json;

/// The frame every entity is drawn in (metres, z up).
pub const FRAME: &str = "world";

#[derive(Serialize, Clone, Copy)]
pub struct Time {
    pub sec: u64,
    pub nsec: u32,
}

impl Time {
    pub fn from_ns(ns: u64) -> Time {
        Time {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

#[derive(Serialize, Clone, Copy)]
pub struct Duration {
    pub sec: i64,
    pub nsec: u32,
}

const FOREVER: Duration = Duration { sec: 0, nsec: 0 };

#[derive(Serialize, Clone, Copy)]
pub struct Vec3 {
    pub x: f32,
    pub y: f32,
    pub z: f32,
}

#[derive(Serialize, Clone, Copy)]
pub struct Quat {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub w: f32,
}

impl Quat {
    /// A rotation by `theta` about +z.
    pub fn yaw(theta: f32) -> Quat {
        let (s, c) = (0.5 * theta).sin_cos();
        Quat {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }
}

#[derive(Serialize, Clone, Copy)]
pub struct Pose {
    pub position: Vec3,
    pub orientation: Quat,
}

impl Pose {
    pub fn at(x: f32, y: f32, z: f32, theta: f32) -> Pose {
        Pose {
            position: Vec3 { x, y, z },
            orientation: Quat::yaw(theta),
        }
    }
}

#[derive(Serialize, Clone, Copy, Debug, PartialEq)]
pub struct Color {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

pub const fn rgba(r: f32, g: f32, b: f32, a: f32) -> Color {
    Color { r, g, b, a }
}

/// Vehicle colours (also used by `tamp render`).
pub const EGO: Color = rgba(0.12, 0.42, 0.95, 1.0);
pub const TRAFFIC: Color = rgba(0.96, 0.6, 0.12, 1.0);
pub const PARKED: Color = rgba(0.62, 0.14, 0.16, 1.0);
pub const ROAD: Color = rgba(0.3, 0.3, 0.32, 1.0);
pub const MARKING: Color = rgba(0.95, 0.95, 0.95, 1.0);
pub const STOP: Color = rgba(0.9, 0.15, 0.15, 0.45);
pub const BOX: Color = rgba(0.95, 0.85, 0.2, 0.35);
pub const PATH: Color = rgba(0.1, 0.85, 0.35, 1.0);

pub fn kind_color(kind: Kind) -> Color {
    match kind {
        Kind::Ego => EGO,
        Kind::Traffic => TRAFFIC,
        Kind::Parked => PARKED,
    }
}

pub fn kind_name(kind: Kind) -> &'static str {
    match kind {
        Kind::Ego => "ego",
        Kind::Traffic => "traffic",
        Kind::Parked => "parked",
    }
}

#[derive(Serialize)]
pub struct Cube {
    pub pose: Pose,
    pub size: Vec3,
    pub color: Color,
}

#[derive(Serialize)]
pub struct Arrow {
    pub pose: Pose,
    pub shaft_length: f32,
    pub shaft_diameter: f32,
    pub head_length: f32,
    pub head_diameter: f32,
    pub color: Color,
}

#[derive(Serialize)]
pub struct Point3 {
    pub x: f32,
    pub y: f32,
    pub z: f32,
}

/// `foxglove.LineType`.
pub const LINE_STRIP: u8 = 0;
pub const LINE_LOOP: u8 = 1;
pub const LINE_LIST: u8 = 2;

#[derive(Serialize)]
pub struct Line {
    #[serde(rename = "type")]
    pub kind: u8,
    pub pose: Pose,
    pub thickness: f32,
    pub scale_invariant: bool,
    pub points: Vec<Point3>,
    pub color: Color,
    pub colors: [Color; 0],
    pub indices: [u32; 0],
}

impl Line {
    pub fn new(kind: u8, thickness: f32, color: Color, points: Vec<Point3>) -> Line {
        Line {
            kind,
            pose: Pose::at(0.0, 0.0, 0.0, 0.0),
            thickness,
            scale_invariant: false,
            points,
            color,
            colors: [],
            indices: [],
        }
    }
}

#[derive(Serialize)]
pub struct Text {
    pub pose: Pose,
    pub billboard: bool,
    pub font_size: f32,
    pub scale_invariant: bool,
    pub color: Color,
    pub text: String,
}

#[derive(Serialize)]
pub struct KeyValue {
    pub key: &'static str,
    pub value: String,
}

#[derive(Serialize)]
pub struct Entity {
    pub timestamp: Time,
    pub frame_id: &'static str,
    pub id: String,
    pub lifetime: Duration,
    pub frame_locked: bool,
    pub metadata: Vec<KeyValue>,
    pub arrows: Vec<Arrow>,
    pub cubes: Vec<Cube>,
    pub spheres: [u8; 0],
    pub cylinders: [u8; 0],
    pub lines: Vec<Line>,
    pub triangles: [u8; 0],
    pub texts: Vec<Text>,
    pub models: [u8; 0],
}

impl Entity {
    pub fn new(timestamp: Time, id: String) -> Entity {
        Entity {
            timestamp,
            frame_id: FRAME,
            id,
            lifetime: FOREVER,
            frame_locked: false,
            metadata: Vec::new(),
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: [],
            cylinders: [],
            lines: Vec::new(),
            triangles: [],
            texts: Vec::new(),
            models: [],
        }
    }
}

#[derive(Serialize)]
pub struct Deletion {
    pub timestamp: Time,
    /// 0 MATCHING_ID, 1 ALL.
    #[serde(rename = "type")]
    pub kind: u8,
    pub id: String,
}

#[derive(Serialize)]
pub struct SceneUpdate {
    pub deletions: Vec<Deletion>,
    pub entities: Vec<Entity>,
}

impl SceneUpdate {
    /// An update that first removes everything the topic showed.
    pub fn replacing(t: Time, entities: Vec<Entity>) -> SceneUpdate {
        SceneUpdate {
            deletions: vec![Deletion {
                timestamp: t,
                kind: 1,
                id: String::new(),
            }],
            entities,
        }
    }
}

fn flat_box(x: [f32; 2], y: [f32; 2], z: f32, h: f32, color: Color) -> Cube {
    Cube {
        pose: Pose::at(0.5 * (x[0] + x[1]), 0.5 * (y[0] + y[1]), z, 0.0),
        size: Vec3 {
            x: x[1] - x[0],
            y: y[1] - y[0],
            z: h,
        },
        color,
    }
}

fn p3(x: f32, y: f32, z: f32) -> Point3 {
    Point3 { x, y, z }
}

/// World-frame axis-aligned extent of a road's surface over its section.
pub fn road_rect(l: &Layout, road: usize) -> ([f32; 2], [f32; 2]) {
    let s = l.section[road];
    let lat = l.surface_lat[road];
    if road == 0 {
        (s, lat)
    } else {
        // Cross road: (s, lat) = (y, -x).
        ([-lat[1], -lat[0]], s)
    }
}

/// The static scene: road surfaces, edge and lane lines, stop regions and lines, the box.
pub fn static_scene(l: &Layout, t: Time) -> SceneUpdate {
    let z_mark = 0.03;
    let mut entities = Vec::new();
    for road in 0..2 {
        let name = if road == 0 { "main" } else { "cross" };
        let (rx, ry) = road_rect(l, road);
        let mut e = Entity::new(t, format!("road/{name}"));
        e.cubes.push(flat_box(rx, ry, -0.02, 0.04, ROAD));
        // Edge lines (solid) and the lane divider (dashed, not across the box).
        let lat = l.surface_lat[road];
        let s = l.section[road];
        let to_w = |s: f32, lat: f32| -> (f32, f32) { if road == 0 { (s, lat) } else { (-lat, s) } };
        let mut edges = Vec::new();
        for edge in lat {
            for (a, b) in [(s[0], l.box_s[road][0]), (l.box_s[road][1], s[1])] {
                let (x0, y0) = to_w(a, edge);
                let (x1, y1) = to_w(b, edge);
                edges.push(p3(x0, y0, z_mark));
                edges.push(p3(x1, y1, z_mark));
            }
        }
        e.lines.push(Line::new(LINE_LIST, 0.15, MARKING, edges));
        let mid = 0.5 * (lat[0] + lat[1]);
        let mut dashes = Vec::new();
        let mut a = s[0];
        while a < s[1] {
            let b = (a + 3.0).min(s[1]);
            let in_box = b > l.box_s[road][0] && a < l.box_s[road][1];
            if !in_box {
                let (x0, y0) = to_w(a, mid);
                let (x1, y1) = to_w(b, mid);
                dashes.push(p3(x0, y0, z_mark));
                dashes.push(p3(x1, y1, z_mark));
            }
            a += 6.0;
        }
        e.lines.push(Line::new(LINE_LIST, 0.12, MARKING, dashes));
        e.metadata.push(KeyValue {
            key: "kind",
            value: "road".into(),
        });
        entities.push(e);

        // Stop region (translucent) and its stop line at the box edge.
        let sr = l.stop_region[road];
        let mut e = Entity::new(t, format!("stop_region/{name}"));
        let (a, b) = (to_w(sr[0], lat[0]), to_w(sr[1], lat[1]));
        let xs = [a.0.min(b.0), a.0.max(b.0)];
        let ys = [a.1.min(b.1), a.1.max(b.1)];
        e.cubes.push(flat_box(xs, ys, 0.01, 0.02, STOP));
        let (x0, y0) = to_w(sr[1], lat[0]);
        let (x1, y1) = to_w(sr[1], lat[1]);
        e.lines.push(Line::new(
            LINE_STRIP,
            0.4,
            MARKING,
            vec![p3(x0, y0, z_mark), p3(x1, y1, z_mark)],
        ));
        e.metadata.push(KeyValue {
            key: "kind",
            value: "stop_region".into(),
        });
        entities.push(e);
    }
    let mut e = Entity::new(t, "intersection".into());
    e.cubes.push(flat_box(l.box_x, l.box_y, 0.015, 0.03, BOX));
    let (bx, by) = (l.box_x, l.box_y);
    e.lines.push(Line::new(
        LINE_LOOP,
        0.1,
        rgba(0.95, 0.85, 0.2, 1.0),
        vec![
            p3(bx[0], by[0], z_mark),
            p3(bx[1], by[0], z_mark),
            p3(bx[1], by[1], z_mark),
            p3(bx[0], by[1], z_mark),
        ],
    ));
    e.metadata.push(KeyValue {
        key: "kind",
        value: "intersection".into(),
    });
    entities.push(e);
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

/// Vehicle height in the scene, m (the world is 2-D).
pub const VEHICLE_HEIGHT: f32 = 1.5;

/// Every vehicle as a cube at its footprint centre, rotated by its heading, with an arrow
/// along the heading and a label.
pub fn vehicles_scene<I: Iterator<Item = VehicleView>>(l: &Layout, t: Time, vehicles: I) -> SceneUpdate {
    let mut entities = Vec::with_capacity(SLOTS);
    for v in vehicles {
        let mut e = Entity::new(t, format!("vehicle/{}", v.slot));
        let color = kind_color(v.kind);
        e.cubes.push(Cube {
            pose: Pose::at(v.cx, v.cy, 0.5 * VEHICLE_HEIGHT, v.theta),
            size: Vec3 {
                x: 2.0 * l.half_length,
                y: 2.0 * l.half_width,
                z: VEHICLE_HEIGHT,
            },
            color,
        });
        e.arrows.push(Arrow {
            pose: Pose::at(v.cx, v.cy, VEHICLE_HEIGHT + 0.1, v.theta),
            shaft_length: 1.5,
            shaft_diameter: 0.25,
            head_length: 0.8,
            head_diameter: 0.6,
            color: MARKING,
        });
        e.texts.push(Text {
            pose: Pose::at(v.cx, v.cy, VEHICLE_HEIGHT + 1.2, 0.0),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: MARKING,
            text: if v.kind == Kind::Ego {
                format!("ego {:.1} m/s", v.v)
            } else {
                format!("{} {:.1} m/s", v.slot, v.v)
            },
        });
        e.metadata.push(KeyValue {
            key: "kind",
            value: kind_name(v.kind).into(),
        });
        e.metadata.push(KeyValue {
            key: "slot",
            value: v.slot.to_string(),
        });
        entities.push(e);
    }
    SceneUpdate::replacing(t, entities)
}

/// The constant text of `vehicles_scene`'s entities (field names, sizes, colours), built once
/// per recording for `write_vehicles_scene`: the text between two values is one piece.
pub struct VehiclesText {
    /// After the entity's timestamp, up to its slot number.
    id: String,
    /// Per kind (`kind_index`): after the slot number in the id, up to the slot in the metadata.
    meta: [String; 3],
    /// After the metadata's slot: up to the arrow's x.
    arrows: String,
    /// Per primitive (arrow, cube): after the position's y, up to the orientation's z.
    z: [String; 2],
    /// Per primitive (arrow, cube): after the orientation's w, up to the next x (for the cube,
    /// up to its colour).
    after_pose: [String; 2],
    /// Per kind: the cube's colour, up to the label's x.
    cube_end: [String; 3],
    /// After the label's y, up to its text.
    text: String,
    /// Room for the numbers of one tick's entity (no allocation per tick).
    scratch: std::cell::RefCell<Vec<u8>>,
}

fn number(v: f32) -> String {
    let mut out = Vec::new();
    json::f32(&mut out, v);
    String::from_utf8(out).expect("JSON text is UTF-8")
}

fn color_text(c: Color) -> String {
    format!(
        "{{\"r\":{},\"g\":{},\"b\":{},\"a\":{}}}",
        number(c.r),
        number(c.g),
        number(c.b),
        number(c.a)
    )
}

fn kind_index(kind: Kind) -> usize {
    match kind {
        Kind::Ego => 0,
        Kind::Traffic => 1,
        Kind::Parked => 2,
    }
}

const KINDS: [Kind; 3] = [Kind::Ego, Kind::Traffic, Kind::Parked];

impl VehiclesText {
    pub fn new(l: &Layout) -> VehiclesText {
        let h = VEHICLE_HEIGHT;
        let z = |height: f32| {
            format!(
                ",\"z\":{}}},\"orientation\":{{\"x\":{n},\"y\":{n},\"z\":",
                number(height),
                n = number(0.0)
            )
        };
        let mut frame = Vec::new();
        json::string(&mut frame, FRAME);
        VehiclesText {
            id: format!(
                ",\"frame_id\":{},\"id\":\"vehicle/",
                String::from_utf8(frame).expect("UTF-8")
            ),
            meta: KINDS.map(|k| {
                format!(
                    "\",\"lifetime\":{{\"sec\":0,\"nsec\":0}},\"frame_locked\":false,\
                     \"metadata\":[{{\"key\":\"kind\",\"value\":\"{}\"}},{{\"key\":\"slot\",\"value\":\"",
                    kind_name(k)
                )
            }),
            arrows: "\"}],\"arrows\":[{\"pose\":{\"position\":{\"x\":".into(),
            z: [z(h + 0.1), z(0.5 * h)],
            after_pose: [
                format!(
                    "}}}},\"shaft_length\":{},\"shaft_diameter\":{},\"head_length\":{},\"head_diameter\":{},\
                     \"color\":{}}}],\"cubes\":[{{\"pose\":{{\"position\":{{\"x\":",
                    number(1.5),
                    number(0.25),
                    number(0.8),
                    number(0.6),
                    color_text(MARKING)
                ),
                format!(
                    "}}}},\"size\":{{\"x\":{},\"y\":{},\"z\":{}}},\"color\":",
                    number(2.0 * l.half_length),
                    number(2.0 * l.half_width),
                    number(h)
                ),
            ],
            cube_end: KINDS.map(|k| {
                format!(
                    "{}}}],\"spheres\":[],\"cylinders\":[],\"lines\":[],\"triangles\":[],\
                     \"texts\":[{{\"pose\":{{\"position\":{{\"x\":",
                    color_text(kind_color(k))
                )
            }),
            text: format!(
                ",\"z\":{}}},\"orientation\":{{\"x\":{z},\"y\":{z},\"z\":{z},\"w\":{w}}}}},\"billboard\":true,\
                 \"font_size\":{},\"scale_invariant\":true,\"color\":{},\"text\":",
                number(h + 1.2),
                number(14.0),
                color_text(MARKING),
                z = number(0.0),
                w = number(1.0),
            ),
            scratch: std::cell::RefCell::new(Vec::with_capacity(128)),
        }
    }
}

/// Appends `format!("{v:.1}")` without `core::fmt` (its exact-precision path cost a recorded
/// tick about a microsecond): an `f32` times 10 is exact in `f64`, and `core::fmt` rounds the
/// exact value half to even, as `round_ties_even` does; a negative value keeps its sign
/// ("-0.0"). Huge or non-finite values go through `core::fmt`.
pub fn one_decimal(out: &mut Vec<u8>, v: f32) {
    let x = f64::from(v) * 10.0;
    if !x.is_finite() || x.abs() >= 1e18 {
        use std::io::Write;
        let _ = write!(out, "{v:.1}");
        return;
    }
    let r = x.abs().round_ties_even() as u64;
    if v.is_sign_negative() {
        out.push(b'-');
    }
    json::uint(out, r / 10);
    out.push(b'.');
    out.push(b'0' + (r % 10) as u8);
}

/// Writes `vehicles_scene(l, t, vehicles)` as JSON to `out`: the same bytes `serde_json` writes,
/// without its per-field work (a recorded tick's largest message).
pub fn write_vehicles_scene<I: Iterator<Item = VehicleView>>(
    out: &mut Vec<u8>,
    text: &VehiclesText,
    t: Time,
    vehicles: I,
) {
    // The timestamp, then per entity its four numbers, in one scratch buffer.
    let mut scratch = text.scratch.borrow_mut();
    let buf = &mut *scratch;
    buf.clear();
    json::raw(buf, "{\"sec\":");
    json::uint(buf, t.sec);
    json::raw(buf, ",\"nsec\":");
    json::uint(buf, u64::from(t.nsec));
    buf.push(b'}');
    let time_end = buf.len();
    json::raw(out, "{\"deletions\":[{\"timestamp\":");
    out.extend_from_slice(&buf[..time_end]);
    json::raw(out, ",\"type\":1,\"id\":\"\"}],\"entities\":[");
    for (i, v) in vehicles.enumerate() {
        if i > 0 {
            out.push(b',');
        }
        let q = Quat::yaw(v.theta);
        buf.truncate(time_end);
        let mut ends = [0; 4];
        for (end, value) in ends.iter_mut().zip([v.cx, v.cy, q.z, q.w]) {
            json::f32(buf, value);
            *end = buf.len();
        }
        let time = &buf[..time_end];
        let (x, y) = (&buf[time_end..ends[0]], &buf[ends[0]..ends[1]]);
        let (qz, qw) = (&buf[ends[1]..ends[2]], &buf[ends[2]..ends[3]]);
        let kind = kind_index(v.kind);
        json::raw(out, "{\"timestamp\":");
        out.extend_from_slice(time);
        json::raw(out, &text.id);
        json::uint(out, v.slot as u64);
        json::raw(out, &text.meta[kind]);
        json::uint(out, v.slot as u64);
        json::raw(out, &text.arrows);
        // Arrow, then cube: position and heading.
        for k in 0..2 {
            out.extend_from_slice(x);
            json::raw(out, ",\"y\":");
            out.extend_from_slice(y);
            json::raw(out, &text.z[k]);
            out.extend_from_slice(qz);
            json::raw(out, ",\"w\":");
            out.extend_from_slice(qw);
            json::raw(out, &text.after_pose[k]);
        }
        json::raw(out, &text.cube_end[kind]);
        out.extend_from_slice(x);
        json::raw(out, ",\"y\":");
        out.extend_from_slice(y);
        json::raw(out, &text.text);
        // The label, as `vehicles_scene` formats it (digits, letters, '.', '-': nothing to escape).
        if v.kind == Kind::Ego {
            json::raw(out, "\"ego ");
        } else {
            out.push(b'"');
            json::uint(out, v.slot as u64);
            out.push(b' ');
        }
        one_decimal(out, v.v);
        json::raw(out, " m/s\"");
        json::raw(out, "}],\"models\":[]}");
    }
    json::raw(out, "]}");
}

/// The ego's planned path as a line (or nothing: the previous path is removed).
pub fn path_scene(t: Time, path: Option<&[(f32, f32)]>) -> SceneUpdate {
    let entities = match path {
        Some(p) => {
            let mut e = Entity::new(t, "ego/planned_path".into());
            e.lines.push(Line::new(
                LINE_STRIP,
                0.3,
                PATH,
                p.iter().map(|&(x, y)| p3(x, y, 0.08)).collect(),
            ));
            vec![e]
        }
        None => Vec::new(),
    };
    SceneUpdate::replacing(t, entities)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_decimal_is_core_fmt() {
        let check = |v: f32| {
            let mut out = Vec::new();
            one_decimal(&mut out, v);
            assert_eq!(String::from_utf8(out).unwrap(), format!("{v:.1}"), "{v:e}");
        };
        // Every 9973rd bit pattern (both signs, all magnitudes), ties (k / 20, k / 4), signed zeros,
        // the huge and the non-finite.
        let mut b: u32 = 0;
        while let Some(next) = b.checked_add(9973) {
            check(f32::from_bits(b));
            b = next;
        }
        for k in -20_000..20_000 {
            check(k as f32 * 0.05);
            check(k as f32 * 0.25);
        }
        for v in [
            0.0,
            -0.0,
            -0.04,
            1e-30,
            f32::MAX,
            f32::MIN,
            f32::NAN,
            f32::INFINITY,
        ] {
            check(v);
        }
    }
}
