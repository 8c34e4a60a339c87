//! `foxglove.SceneUpdate` and `foxglove.FrameTransforms` messages (the official JSON schemas in
//! `SceneUpdate.json` and `FrameTransforms.json`), built from the world's geometry and vehicles.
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
    pub frame_id: String,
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
            frame_id: FRAME.into(),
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

/// The frame a vehicle's entity is drawn in: the vehicle's own (x forward, y left, origin at
/// the footprint centre on the ground), placed in `FRAME` by `/scene/transforms`.
pub fn vehicle_frame(slot: usize) -> String {
    format!("vehicle/{slot}")
}

/// Every vehicle as an entity locked to its own frame (`vehicle_frame`): a cube, an arrow along
/// the heading and a label. The entities do not move: `vehicle_transforms` moves their frames,
/// so this is written only when the set of vehicles changes (one per vehicle `SceneUpdate`
/// a tick would be half of a recording's bytes).
pub fn vehicles_scene<I: Iterator<Item = VehicleView>>(l: &Layout, t: Time, vehicles: I) -> SceneUpdate {
    let mut entities = Vec::with_capacity(SLOTS);
    for v in vehicles {
        let id = vehicle_frame(v.slot);
        let mut e = Entity::new(t, id.clone());
        e.frame_id = id;
        e.frame_locked = true;
        e.cubes.push(Cube {
            pose: Pose::at(0.0, 0.0, 0.5 * VEHICLE_HEIGHT, 0.0),
            size: Vec3 {
                x: 2.0 * l.half_length,
                y: 2.0 * l.half_width,
                z: VEHICLE_HEIGHT,
            },
            color: kind_color(v.kind),
        });
        e.arrows.push(Arrow {
            pose: Pose::at(0.0, 0.0, VEHICLE_HEIGHT + 0.1, 0.0),
            shaft_length: 1.5,
            shaft_diameter: 0.25,
            head_length: 0.8,
            head_diameter: 0.6,
            color: MARKING,
        });
        e.texts.push(Text {
            pose: Pose::at(0.0, 0.0, VEHICLE_HEIGHT + 1.2, 0.0),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: MARKING,
            text: label(v.slot, v.kind),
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

/// A vehicle's label: "ego", or its slot and kind ("3 traffic").
pub fn label(slot: usize, kind: Kind) -> String {
    match kind {
        Kind::Ego => "ego".into(),
        _ => format!("{slot} {}", kind_name(kind)),
    }
}

/// `foxglove.FrameTransform`.
#[derive(Serialize)]
pub struct FrameTransform {
    pub timestamp: Time,
    pub parent_frame_id: &'static str,
    pub child_frame_id: String,
    pub translation: Vec3,
    pub rotation: Quat,
}

/// `foxglove.FrameTransforms` (the official JSON schema in `FrameTransforms.json`).
#[derive(Serialize)]
pub struct FrameTransforms {
    pub transforms: Vec<FrameTransform>,
}

/// Where every vehicle is at `t`: its frame's origin at its footprint centre, rotated by its
/// heading, in `FRAME`.
pub fn vehicle_transforms<I: Iterator<Item = VehicleView>>(t: Time, vehicles: I) -> FrameTransforms {
    FrameTransforms {
        transforms: vehicles
            .map(|v| FrameTransform {
                timestamp: t,
                parent_frame_id: FRAME,
                child_frame_id: vehicle_frame(v.slot),
                translation: Vec3 {
                    x: v.cx,
                    y: v.cy,
                    z: 0.0,
                },
                rotation: Quat::yaw(v.theta),
            })
            .collect(),
    }
}

/// The constant text of `vehicle_transforms` (escaped once per recording), for
/// `write_vehicle_transforms`.
pub struct TransformsText {
    /// Up to a vehicle's slot: `,"parent_frame_id":"world","child_frame_id":"vehicle/`.
    frame: String,
    /// After the translation's y, up to the rotation's z.
    rotation: String,
}

impl TransformsText {
    pub fn new() -> TransformsText {
        let mut parent = Vec::new();
        json::string(&mut parent, FRAME);
        let zero = number(0.0);
        TransformsText {
            frame: format!(
                ",\"parent_frame_id\":{},\"child_frame_id\":\"vehicle/",
                String::from_utf8(parent).expect("JSON text is UTF-8")
            ),
            rotation: format!(",\"z\":{zero}}},\"rotation\":{{\"x\":{zero},\"y\":{zero},\"z\":"),
        }
    }
}

impl Default for TransformsText {
    fn default() -> Self {
        TransformsText::new()
    }
}

fn number(v: f32) -> String {
    let mut out = Vec::new();
    json::f32(&mut out, v);
    String::from_utf8(out).expect("JSON text is UTF-8")
}

/// Writes `vehicle_transforms(t, vehicles)` as JSON to `out`: the same bytes `serde_json`
/// writes, without its per-field work (written every tick).
pub fn write_vehicle_transforms<I: Iterator<Item = VehicleView>>(
    out: &mut Vec<u8>,
    text: &TransformsText,
    t: Time,
    vehicles: I,
) {
    json::raw(out, "{\"transforms\":[");
    // Every transform has the same timestamp: formatted for the first, copied for the others.
    let mut stamp = 0..0;
    for (i, v) in vehicles.enumerate() {
        if i > 0 {
            out.push(b',');
        }
        let q = Quat::yaw(v.theta);
        if i == 0 {
            let start = out.len();
            json::raw(out, "{\"timestamp\":{\"sec\":");
            json::uint(out, t.sec);
            json::raw(out, ",\"nsec\":");
            json::uint(out, u64::from(t.nsec));
            out.push(b'}');
            stamp = start..out.len();
        } else {
            out.extend_from_within(stamp.clone());
        }
        json::raw(out, &text.frame);
        json::uint(out, v.slot as u64);
        json::raw(out, "\",\"translation\":{\"x\":");
        json::f32(out, v.cx);
        json::raw(out, ",\"y\":");
        json::f32(out, v.cy);
        json::raw(out, &text.rotation);
        json::f32(out, q.z);
        json::raw(out, ",\"w\":");
        json::f32(out, q.w);
        json::raw(out, "}}");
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
