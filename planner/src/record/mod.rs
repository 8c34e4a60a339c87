//! Recordings: one world's episode as an MCAP file that Foxglove (and every MCAP reader) opens.
//!
//! ```no_run
//! # fn main() -> Result<(), tamp::record::RecordError> {
//! # let batch: tamp_engine::WorldBatch = unimplemented!();
//! use tamp::record::Recorder;
//! let mut rec = Recorder::create("episode.mcap", &batch)?;   // static scene, layout
//! rec.record_info(&[("scenario", "stopped-car"), ("seed", "3")])?;
//! rec.record_tick(&batch, 0, None, None)?;                   // tick 0, then after every step
//! // rec.record_plan(time_s, &tree)?;                        // after every planning step
//! rec.finish()?;
//! # Ok(()) }
//! ```
//!
//! Log time = simulated time (tick x dt) in nanoseconds; one recording holds one episode.
//! Channels (all JSON-encoded, each with a JSON schema; see `docs/recordings.md`):
//!
//! | topic | schema | when |
//! |---|---|---|
//! | `/scene/road` | `foxglove.SceneUpdate` | once, t = 0 |
//! | `/scene/vehicles` | `foxglove.SceneUpdate` | tick 0, and ticks where a vehicle came or went |
//! | `/scene/transforms` | `foxglove.FrameTransforms` | every tick |
//! | `/scene/planned_path` | `foxglove.SceneUpdate` | ticks with a planned path (and the first without) |
//! | `/world/layout` | `tamp.Layout` | once, t = 0 |
//! | `/run/info` | `tamp.RunInfo` | `record_info` |
//! | `/ego/state` | `tamp.EgoState` | every tick |
//! | `/vehicles` | `tamp.Vehicles` | every tick |
//! | `/predicates` | `tamp.Predicates` | every tick |
//! | `/ltl` | `tamp.Monitors` | every tick |
//! | `/reward` | `tamp.Reward` | every tick |
//! | `/option` | `tamp.Option` | every tick |
//! | `/plan/tree` | `tamp.SearchTree` | `record_plan` |
//!
//! A vehicle is an entity locked to its own frame `vehicle/<slot>` (cube, heading arrow, label),
//! and `/scene/transforms` moves the frames: the per-tick scene is one transform per vehicle
//! rather than whole entities (which were half of a recording's bytes).
//!
//! Durability: a zstd chunk is closed every `FLUSH_TICKS` ticks and written to the file, so a
//! killed process leaves a file readable up to the last closed chunk (the schemas and channels,
//! uncompressed, and the first chunk, with the layout and road, are written as soon as the
//! writer thread has them); `finish` (or dropping the recorder, as a panic does) writes the
//! index and footer. Long loops that record should stop when their `tamp::cancel::Cancel` flag
//! (set by the command line's signal handler) says so, then `finish`. The period stays 20 ticks (2 s simulated), not worth a longer window lost to a kill
//! in a `tamp plan`, where 2 s simulated is two searches of wall time.
//!
//! The file is written by `writer.rs` (not the `mcap` crate's writer, which the reader and the
//! tests still use): each message is a whole MCAP record as soon as it is written, a batch of
//! `BATCH_TICKS` ticks becomes a chunk without a copy, and a chunk is compressed with one zstd
//! call (level -3, a fast level: see `writer::ZSTD_LEVEL`).
//!
//! Threads: the calling thread writes the messages (JSON and record heads) into a batch buffer
//! and its CRC; a writer thread compresses each batch as a chunk, writes the message indexes and
//! the file, and finishes it (or the calling thread does that itself, `WriterMode::Inline`:
//! cheaper where the other cores are busy; the file is the same byte for byte). They meet once per chunk: a bounded queue of jobs, and three batch
//! buffers that go round (where the writer lags, the recorder waits for one rather than touch
//! fresh memory), so the file trails the simulation by at most about two chunks; `flush` waits
//! until the chunk is in the file. The writer starts before the calling thread opens the file
//! (it makes its zstd context meanwhile), and answers `finish` before it frees anything; what a
//! finished recording used (buffers, zstd context) stays for the next one in the process.
//!
//! Cost (issue #8: an unrecorded run pays nothing, a recorded one-world `tamp sim` less than
//! 2x; `tamp bench record` measures it, `docs/recordings.md` has the figures). A recorded tick
//! is about 2.5 KB of JSON, so the per-tick messages are written by hand (`json.rs`: field names
//! escaped once, predicate objects cached per mask, no `core::fmt`; the same bytes `serde_json`
//! writes, checked by the unit tests), and the per-file work is kept small (the official schema
//! is minified at compile time, the own schemas are written as text, an existing file is
//! replaced rather than truncated: see `create_file`). What remains is zstd on the writer
//! thread (a 20-tick chunk of about 57 KB takes 90-200 us, the first chunks of a process up to
//! four times that), the JSON on the calling thread (5-10 us per tick) and the per-process
//! start (the writer thread, the file).

pub mod draw;
pub mod font;
mod json;
pub mod picture;
pub mod read;
pub mod scene;
mod schemas;
mod writer;

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::{OnceLock, mpsc};

use serde::Serialize;
use tamp_engine::layout::Layout;
use tamp_engine::world::rules::MAX_MONITORS;
use tamp_engine::world::{REWARD_TERMS, VehicleView, WorldStatus};
use tamp_engine::{Kind, Predicate, WorldBatch};
use writer::{Mcap, MessageAt};

pub use read::{Recording, TickFrame, VehicleFrame};

/// Topic names.
pub mod topics {
    pub const ROAD: &str = "/scene/road";
    pub const VEHICLES: &str = "/scene/vehicles";
    pub const TRANSFORMS: &str = "/scene/transforms";
    pub const PLANNED_PATH: &str = "/scene/planned_path";
    pub const LAYOUT: &str = "/world/layout";
    pub const INFO: &str = "/run/info";
    pub const EGO: &str = "/ego/state";
    pub const VEHICLE_STATES: &str = "/vehicles";
    pub const PREDICATES: &str = "/predicates";
    pub const LTL: &str = "/ltl";
    pub const REWARD: &str = "/reward";
    pub const OPTION: &str = "/option";
    pub const TREE: &str = "/plan/tree";
}

/// Ticks between forced chunk flushes (2 s of simulated time at dt = 0.1 s).
pub const FLUSH_TICKS: u32 = 20;

/// The official `foxglove.SceneUpdate` JSON schema (from `@foxglove/schemas` 2.1.0, MIT;
/// generated by foxglove/foxglove-sdk, formerly foxglove/schemas). Recordings embed it
/// without indentation (the same JSON document).
pub const SCENE_UPDATE_SCHEMA: &str = include_str!("SceneUpdate.json");

const SCENE_UPDATE_COMPACT_LEN: usize = json::minified_len(SCENE_UPDATE_SCHEMA.as_bytes());
/// `SCENE_UPDATE_SCHEMA` without its indentation (40% of the bytes; every recording holds it
/// twice, in the data section and in the summary), computed at compile time.
static SCENE_UPDATE_COMPACT: [u8; SCENE_UPDATE_COMPACT_LEN] = json::minify(SCENE_UPDATE_SCHEMA.as_bytes());

/// The official `foxglove.FrameTransforms` JSON schema (foxglove/foxglove-sdk, MIT), embedded
/// minified like `SCENE_UPDATE_SCHEMA`.
pub const FRAME_TRANSFORMS_SCHEMA: &str = include_str!("FrameTransforms.json");

const FRAME_TRANSFORMS_COMPACT_LEN: usize = json::minified_len(FRAME_TRANSFORMS_SCHEMA.as_bytes());
static FRAME_TRANSFORMS_COMPACT: [u8; FRAME_TRANSFORMS_COMPACT_LEN] =
    json::minify(FRAME_TRANSFORMS_SCHEMA.as_bytes());

/// An error writing a recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: the recording is already finished")]
    Finished { path: PathBuf },
    #[error("TAMP_RECORD_WRITER={value:?}: expected auto, thread or inline")]
    WriterMode { value: String },
}

/// One node of a search tree, as the planner reports it.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct TreeNode {
    /// Parent node index (`None` for the root).
    pub parent: Option<usize>,
    /// The option that leads into this node (the root's is free-form, e.g. "root").
    pub option: String,
    pub visits: u32,
    /// Mean value (undiscounted return) of the node.
    pub value: f32,
    /// Why the node is terminal: "collision", "violation", "goal", "off_road", "timeout",
    /// "depth", ...; `None` for an open node.
    pub terminal: Option<String>,
}

/// One planning step's search tree: nodes (root first) and the chosen path as node indices.
#[derive(Clone, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct TreeRecord {
    pub nodes: Vec<TreeNode>,
    pub chosen_path: Vec<usize>,
}

/// The recording's channels, in the order they are added to the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Topic {
    Road,
    Vehicles,
    Transforms,
    Path,
    Layout,
    Info,
    Ego,
    VehicleStates,
    Predicates,
    Ltl,
    Reward,
    Option,
    Tree,
}

const TOPICS: usize = 13;

/// The constant text of the per-tick messages (field names and vocabularies, escaped once).
struct Text {
    transforms: scene::TransformsText,
    /// Per predicate (`Predicate::ALL` order): `"name":false` and `"name":true`.
    preds: Vec<[String; 2]>,
    /// The `{name: bool}` objects of the masks seen so far (an episode sees a few dozen).
    pred_objects: RefCell<Vec<(u32, Box<[u8]>)>>,
    /// Per reward term: `"name":`.
    terms: Vec<String>,
}

impl Text {
    fn new() -> Text {
        let preds = Predicate::ALL
            .iter()
            .map(|p| [false, true].map(|b| format!("{}{b}", json::key(p.name()))))
            .collect();
        Text {
            transforms: scene::TransformsText::new(),
            preds,
            pred_objects: RefCell::new(Vec::new()),
            terms: REWARD_TERMS.iter().map(|t| json::key(t)).collect(),
        }
    }
}

/// The fields every per-tick message starts with: `{"tick":T,"time_s":S` (written once per
/// tick and copied into each message).
fn write_tick(out: &mut Vec<u8>, tick: u32, time_s: f32) {
    json::raw(out, "{\"tick\":");
    json::uint(out, u64::from(tick));
    json::raw(out, ",\"time_s\":");
    json::f32(out, time_s);
}

/// Masks whose predicate objects `Text` keeps.
const PRED_OBJECTS: usize = 64;

/// A predicate mask as `{name: bool}` in `Predicate::ALL` order.
fn write_preds(out: &mut Vec<u8>, text: &Text, mask: u32) {
    let mut known = text.pred_objects.borrow_mut();
    if let Some((_, object)) = known.iter().find(|(m, _)| *m == mask) {
        out.extend_from_slice(object);
        return;
    }
    let start = out.len();
    out.push(b'{');
    for (i, (p, kv)) in Predicate::ALL.iter().zip(&text.preds).enumerate() {
        if i > 0 {
            out.push(b',');
        }
        json::raw(out, &kv[usize::from(p.holds(mask))]);
    }
    out.push(b'}');
    if known.len() < PRED_OBJECTS {
        known.push((mask, out[start..].into()));
    }
}

/// `/ego/state` (`tamp.EgoState`).
fn write_ego(out: &mut Vec<u8>, world: usize, s: &WorldStatus, head: &[u8], v: &VehicleView) {
    out.extend_from_slice(head);
    json::raw(out, ",\"world\":");
    json::uint(out, world as u64);
    json::raw(out, ",\"world_index\":");
    json::uint(out, s.world_index);
    write_floats(
        out,
        &[
            (",\"x\":", v.px),
            (",\"y\":", v.py),
            (",\"theta\":", v.theta),
            (",\"v\":", v.v),
            (",\"psi\":", v.psi),
            (",\"cx\":", v.cx),
            (",\"cy\":", v.cy),
        ],
    );
    json::raw(out, ",\"lane\":");
    json::uint(out, u64::from(v.lane));
    write_floats(
        out,
        &[
            (",\"v_ref\":", s.v_ref),
            (",\"a\":", v.acc),
            (",\"psi_dot\":", v.steer_rate),
            (",\"reward\":", s.last_reward),
            (",\"episode_return\":", s.episode_return),
        ],
    );
    json::raw(out, ",\"done\":");
    json::boolean(out, s.done);
    json::raw(out, ",\"reason\":");
    json::string(out, s.reason.name());
    out.push(b'}');
}

/// `,"key":value` for each (`,"key":`, value) pair.
fn write_floats(out: &mut Vec<u8>, fields: &[(&str, f32)]) {
    for &(key, value) in fields {
        json::raw(out, key);
        json::f32(out, value);
    }
}

/// The start of the `i`-th vehicle of a list: `{"slot":N,"kind":"..."` (after a comma but for
/// the first).
fn write_vehicle_id(out: &mut Vec<u8>, i: usize, v: &VehicleView) {
    if i > 0 {
        out.push(b',');
    }
    json::raw(out, "{\"slot\":");
    json::uint(out, v.slot as u64);
    json::raw(out, ",\"kind\":");
    json::string(out, scene::kind_name(v.kind));
}

/// `/vehicles` (`tamp.Vehicles`): every vehicle's slot, kind, footprint centre, heading, speed.
fn write_vehicle_states(out: &mut Vec<u8>, head: &[u8], vehicles: &[VehicleView]) {
    out.extend_from_slice(head);
    json::raw(out, ",\"vehicles\":[");
    for (i, v) in vehicles.iter().enumerate() {
        write_vehicle_id(out, i, v);
        write_floats(
            out,
            &[
                (",\"cx\":", v.cx),
                (",\"cy\":", v.cy),
                (",\"theta\":", v.theta),
                (",\"v\":", v.v),
            ],
        );
        out.push(b'}');
    }
    json::raw(out, "]}");
}

/// `/predicates` (`tamp.Predicates`): the ego's predicates, and every other vehicle's.
fn write_predicates(out: &mut Vec<u8>, text: &Text, head: &[u8], ego_mask: u32, vehicles: &[VehicleView]) {
    out.extend_from_slice(head);
    json::raw(out, ",\"ego\":");
    write_preds(out, text, ego_mask);
    json::raw(out, ",\"vehicles\":[");
    for (i, v) in vehicles.iter().filter(|v| v.slot != 0).enumerate() {
        write_vehicle_id(out, i, v);
        json::raw(out, ",\"predicates\":");
        write_preds(out, text, v.mask);
        out.push(b'}');
    }
    json::raw(out, "]}");
}

/// `/ltl` (`tamp.Monitors`): each global rule's state and verdict, and the running option's.
fn write_monitors(
    out: &mut Vec<u8>,
    batch: &WorldBatch,
    world: usize,
    head: &[u8],
    running_option: Option<&str>,
) {
    let states = batch.monitor_states(world);
    out.extend_from_slice(head);
    json::raw(out, ",\"rules\":[");
    for (i, table) in batch.rules().global.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        json::raw(out, "{\"index\":");
        json::uint(out, i as u64);
        json::raw(out, ",\"state\":");
        json::uint(out, u64::from(states[i]));
        json::raw(out, ",\"verdict\":");
        json::string(out, table.verdict(states[i]).as_str());
        out.push(b'}');
    }
    json::raw(out, "],\"option\":");
    match running_option {
        Some(name) => {
            json::raw(out, "{\"option\":");
            json::string(out, name);
            json::raw(out, ",\"state\":");
            json::uint(out, u64::from(states[MAX_MONITORS - 1]));
            json::raw(out, ",\"violated\":");
            json::boolean(out, batch.option_violated(world));
            out.push(b'}');
        }
        None => json::raw(out, "null"),
    }
    out.push(b'}');
}

/// `/reward` (`tamp.Reward`): the terms unweighted and as -w t^2, the step reward, the return.
fn write_reward(
    out: &mut Vec<u8>,
    text: &Text,
    batch: &WorldBatch,
    world: usize,
    s: &WorldStatus,
    head: &[u8],
) {
    let terms = batch.reward_terms(world);
    let w = &batch.params().weights;
    out.extend_from_slice(head);
    for (field, weighted) in [(",\"terms\":{", false), ("},\"weighted\":{", true)] {
        json::raw(out, field);
        for (i, key) in text.terms.iter().enumerate() {
            if i > 0 {
                out.push(b',');
            }
            json::raw(out, key);
            let t = terms[i];
            json::f32(out, if weighted { -w[i] * t * t } else { t });
        }
    }
    json::raw(out, "},\"reward\":");
    json::f32(out, s.last_reward);
    json::raw(out, ",\"episode_return\":");
    json::f32(out, s.episode_return);
    out.push(b'}');
}

/// `/option` (`tamp.Option`): the running option and its ticks.
fn write_option(out: &mut Vec<u8>, head: &[u8], running_option: Option<&str>, option_ticks: u32) {
    out.extend_from_slice(head);
    json::raw(out, ",\"option\":");
    match running_option {
        Some(name) => json::string(out, name),
        None => json::raw(out, "null"),
    }
    json::raw(out, ",\"option_ticks\":");
    json::uint(out, u64::from(option_ticks));
    out.push(b'}');
}

/// What the recorder's writer thread is asked to do, in order.
enum Job {
    /// Messages (a batch of ticks, or one call's): their records back to back, and where
    /// each starts; `flush`: then close the chunk and write it to the file (one hand-over
    /// for both).
    Messages {
        data: Vec<u8>,
        heads: Vec<MessageAt>,
        /// CRC-32 of `data`, computed by the calling thread, which has just written it (the
        /// writer thread would read it from the other core's cache first).
        crc: u32,
        flush: bool,
    },
    /// A metadata record: name and map.
    Metadata(String, BTreeMap<String, String>),
    /// Close the current chunk and flush it to the file; `done` hears when it is there.
    Flush { done: Option<mpsc::Sender<()>> },
}

/// Writes one world's episode to an MCAP file.
///
/// The calling thread writes the messages' JSON, gathering `BATCH_TICKS` ticks at a time. With
/// a writer thread (`WriterMode`), that thread owns the MCAP writer (zstd, indexes, the file)
/// and gets each batch, and every `FLUSH_TICKS` ticks the order to close the chunk, through a
/// short queue, in order, so compression overlaps the simulation and the threads meet once per
/// batch, not once per message; `finish` (or dropping the recorder) waits for it to write
/// everything. Inline, the calling thread does the same work itself at those points. The file
/// is the same byte for byte either way.
pub struct Recorder {
    path: PathBuf,
    /// `None` once finished or failed.
    jobs: Option<mpsc::SyncSender<Job>>,
    /// Buffers the writer thread is done with, for the next batches.
    spare: mpsc::Receiver<(Vec<u8>, Vec<MessageAt>)>,
    /// Batch buffers made so far (at most `BUFFERS`).
    buffers: usize,
    /// The writer thread, until its outcome is known (`None` inline).
    thread: Option<std::thread::JoinHandle<()>>,
    /// Inline (`WriterMode::Inline`), the writer itself, until finished or failed.
    inline: Option<Inline>,
    /// How the file ended: written and closed, or the error that stopped the writer thread.
    outcome: mpsc::Receiver<std::io::Result<()>>,
    /// The messages gathered since the last `send`.
    out: Gathered,
    text: Text,
    dt: f32,
    dt_ns: u64,
    /// The recorded world's vehicles of the current tick.
    views: Vec<VehicleView>,
    /// (slot, kind) of the vehicles `/scene/vehicles` last showed (`None`: nothing yet).
    shown: Option<Vec<(usize, Kind)>>,
    /// The current tick's `{"tick":T,"time_s":S` (`write_tick`).
    head: Vec<u8>,
    /// (episode, tick) of the last recorded tick: the same state is not recorded twice.
    last: Option<(u32, u32)>,
    had_path: bool,
    plan_steps: u32,
    ticks: u32,
}

/// Messages written but not yet handed to the writer thread.
struct Gathered {
    /// MCAP message records, back to back (the records of the chunk to be).
    data: Vec<u8>,
    heads: Vec<MessageAt>,
    sequence: u32,
}

impl Gathered {
    /// Adds a message whose JSON `write` appends, as a whole MCAP message record.
    fn push(&mut self, topic: Topic, log_ns: u64, write: impl FnOnce(&mut Vec<u8>)) {
        let start = writer::begin_message(&mut self.data);
        write(&mut self.data);
        let channel = topic as usize;
        writer::end_message(
            &mut self.data,
            start,
            writer::channel_id(channel),
            self.sequence,
            log_ns,
        );
        self.heads.push(MessageAt {
            channel: channel as u8,
            log_time: log_ns,
            at: u32::try_from(start).expect("a batch under 4 GiB"),
        });
        self.sequence = self.sequence.wrapping_add(1);
    }

    /// Adds a message serialised with `serde_json` (messages written once, or rarely).
    fn put<T: Serialize>(&mut self, topic: Topic, log_ns: u64, msg: &T) {
        self.push(topic, log_ns, |out| {
            serde_json::to_writer(out, msg).expect("recording messages serialise")
        });
    }
}

/// Ticks per batch handed to the writer thread (a divisor of `FLUSH_TICKS`): a whole chunk, so
/// that the batch becomes the chunk without a copy and the threads meet once per chunk.
const BATCH_TICKS: u32 = FLUSH_TICKS;

/// The room a batch starts with: `BATCH_TICKS` ticks of 2 to 4.5 KB (a buffer grows when it
/// must; doubling would copy it).
const BATCH_BYTES: usize = 96 * 1024;
const BATCH_HEADS: usize = 10 * BATCH_TICKS as usize;

/// Batch buffers a recorder uses at most: one being filled, one queued, one the writer thread
/// is compressing. Where the writer lags, the recorder waits for a buffer back rather than
/// touch fresh memory (page faults cost both threads, and on two cores the writer needs the
/// time anyway).
const BUFFERS: usize = 3;

/// Jobs the writer thread may lag behind before the recorder waits for it (the batch buffers,
/// `BUFFERS`, bound the batches in flight; this the metadata and flush orders besides).
const QUEUE_JOBS: usize = 8;

fn ns(time_s: f64) -> u64 {
    if time_s.is_finite() && time_s > 0.0 {
        (time_s * 1e9).round() as u64
    } else {
        0
    }
}

/// Creates the recording's file. An existing plain file (not a link, one name) is removed and
/// created anew instead of truncated: ext4 starts writing back a truncated and rewritten file
/// when it is closed (`auto_da_alloc`), and truncating a file whose pages are still being
/// written back waits for that I/O, so recording to the same path again soon after cost
/// milliseconds of kernel time. Anything else (a symlink, a hard-linked file, a directory we
/// may not modify) is truncated as before.
fn create_file(path: &Path) -> std::io::Result<File> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let Ok(m) = std::fs::symlink_metadata(path)
            && m.file_type().is_file()
            && m.nlink() == 1
            && m.len() > 0
        {
            let _ = std::fs::remove_file(path);
        }
    }
    File::create(path)
}

/// A float that serialises as `null` when it is not finite (JSON has no NaN).
#[derive(Clone, Copy)]
struct F(f32);

impl Serialize for F {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if self.0.is_finite() {
            s.serialize_f32(self.0)
        } else {
            s.serialize_none()
        }
    }
}

#[derive(Serialize)]
struct LayoutMsg<'a> {
    dt: f32,
    lane_width: f32,
    box_x: [f32; 2],
    box_y: [f32; 2],
    section: [[f32; 2]; 2],
    surface_lat: [[f32; 2]; 2],
    stop_region: [[f32; 2]; 2],
    stop_point: [f32; 2],
    vehicle_length: f32,
    vehicle_width: f32,
    speed_limit: f32,
    seed: u64,
    worlds: usize,
    rules: Vec<&'a str>,
    predicates: Vec<&'static str>,
    reward_terms: &'static [&'static str],
}

#[derive(Serialize)]
struct TreeNodeMsg<'a> {
    id: usize,
    parent: Option<usize>,
    option: &'a str,
    visits: u32,
    value: F,
    terminal: Option<&'a str>,
}

#[derive(Serialize)]
struct TreeMsg<'a> {
    step: u32,
    time_s: f64,
    nodes: Vec<TreeNodeMsg<'a>>,
    chosen_path: &'a [usize],
}

/// Opens the MCAP file on `file`: header, and the schemas and channels (in `Topic` order).
fn open_mcap(file: File) -> std::io::Result<Mcap> {
    // The own schemas are the same for every recording of a process.
    static OWN: OnceLock<schemas::Schemas> = OnceLock::new();
    let s = OWN.get_or_init(schemas::all);
    let json = |name, data: &'static String| writer::SchemaDef {
        name,
        encoding: "jsonschema",
        data: data.as_bytes(),
    };
    let defs = [
        writer::SchemaDef {
            name: "foxglove.SceneUpdate",
            encoding: "jsonschema",
            data: &SCENE_UPDATE_COMPACT,
        },
        writer::SchemaDef {
            name: "foxglove.FrameTransforms",
            encoding: "jsonschema",
            data: &FRAME_TRANSFORMS_COMPACT,
        },
        json("tamp.Layout", &s.layout),
        json("tamp.RunInfo", &s.info),
        json("tamp.EgoState", &s.ego),
        json("tamp.Vehicles", &s.vehicles),
        json("tamp.Predicates", &s.predicates),
        json("tamp.Monitors", &s.monitors),
        json("tamp.Reward", &s.reward),
        json("tamp.Option", &s.option),
        json("tamp.SearchTree", &s.tree),
    ];
    let channel = |topic, schema| writer::ChannelDef {
        topic,
        message_encoding: "json",
        schema,
    };
    // In `Topic` order; the schema as an index into `defs`.
    let channels: [_; TOPICS] = [
        channel(topics::ROAD, 0),
        channel(topics::VEHICLES, 0),
        channel(topics::TRANSFORMS, 1),
        channel(topics::PLANNED_PATH, 0),
        channel(topics::LAYOUT, 2),
        channel(topics::INFO, 3),
        channel(topics::EGO, 4),
        channel(topics::VEHICLE_STATES, 5),
        channel(topics::PREDICATES, 6),
        channel(topics::LTL, 7),
        channel(topics::REWARD, 8),
        channel(topics::OPTION, 9),
        channel(topics::TREE, 10),
    ];
    Mcap::create(
        file,
        concat!("tamp ", env!("CARGO_PKG_VERSION")),
        &defs,
        &channels,
        None,
    )
}

/// The writer thread: makes its zstd context while the calling thread opens the file, then
/// writes every job in order, finishes the file (summary, footer) when the recorder hangs up,
/// and tells `outcome` how it went before it frees its buffers (the recorder does not wait
/// for that, nor for the thread to end).
fn write_jobs(
    handed: mpsc::Receiver<Mcap>,
    jobs: mpsc::Receiver<Job>,
    spare: mpsc::Sender<(Vec<u8>, Vec<MessageAt>)>,
    outcome: mpsc::Sender<std::io::Result<()>>,
) {
    let zstd = Mcap::compressor(lock_pool().writer.take());
    let Ok(mut w) = handed.recv() else {
        return; // the file could not be opened: `Recorder::create` says why
    };
    let result = zstd.and_then(|z| {
        w.set_compressor(z);
        run_jobs(&mut w, jobs, &spare)
    });
    let _ = outcome.send(result);
    if let Some(left) = w.into_leftovers() {
        lock_pool().writer.get_or_insert(left);
    }
}

/// Memory a finished recording leaves for the next one in this process, rather than give it
/// back: the batch buffers and the writer's zstd context. Each would otherwise be unmapped at
/// the end of a recording (a system call that stops the other threads' TLBs) and touched page
/// by page again in the next one.
struct Pool {
    buffers: Vec<(Vec<u8>, Vec<MessageAt>)>,
    writer: Option<writer::Leftovers>,
}

static POOL: std::sync::Mutex<Pool> = std::sync::Mutex::new(Pool {
    buffers: Vec::new(),
    writer: None,
});

fn lock_pool() -> std::sync::MutexGuard<'static, Pool> {
    POOL.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The first chunk, of its own: `/world/layout` and `/scene/road` (the schemas and channels
/// precede it, outside the chunks). The calling thread writes it while the writer thread
/// starts and makes its zstd context, and hands it over at once: the writer compresses it
/// while the first ticks are simulated (a first compression is slow: code and memory that
/// nothing else touched).
struct Opening {
    layout: Layout,
    rules: Vec<String>,
    dt: f32,
    speed_limit: f32,
    seed: u64,
    worlds: usize,
}

/// Room for the opening chunk's messages (the road is about 6 KB).
const OPENING_BYTES: usize = 16 * 1024;

/// Messages of the opening chunk (their sequence numbers come first).
const OPENING_MESSAGES: u32 = 2;

fn write_opening(o: &Opening) -> Gathered {
    let l = &o.layout;
    let layout = LayoutMsg {
        dt: o.dt,
        lane_width: l.lane_width,
        box_x: l.box_x,
        box_y: l.box_y,
        section: l.section,
        surface_lat: l.surface_lat,
        stop_region: l.stop_region,
        stop_point: l.stop_point,
        vehicle_length: 2.0 * l.half_length,
        vehicle_width: 2.0 * l.half_width,
        speed_limit: o.speed_limit,
        seed: o.seed,
        worlds: o.worlds,
        rules: o.rules.iter().map(String::as_str).collect(),
        predicates: Predicate::ALL.iter().map(|p| p.name()).collect(),
        reward_terms: &REWARD_TERMS,
    };
    let mut g = Gathered {
        data: Vec::with_capacity(OPENING_BYTES),
        heads: Vec::with_capacity(OPENING_MESSAGES as usize),
        sequence: 0,
    };
    g.put(Topic::Layout, 0, &layout);
    g.put(Topic::Road, 0, &scene::static_scene(l, scene::Time::from_ns(0)));
    debug_assert_eq!(g.sequence, OPENING_MESSAGES);
    g
}

fn run_jobs(
    w: &mut Mcap,
    jobs: mpsc::Receiver<Job>,
    spare: &mpsc::Sender<(Vec<u8>, Vec<MessageAt>)>,
) -> std::io::Result<()> {
    for job in jobs {
        run_job(w, job, spare)?;
    }
    w.finish()
}

/// Does one job (on the writer thread, or inline on the calling thread).
fn run_job(w: &mut Mcap, job: Job, spare: &mpsc::Sender<(Vec<u8>, Vec<MessageAt>)>) -> std::io::Result<()> {
    match job {
        Job::Messages {
            data,
            mut heads,
            crc,
            flush,
        } => {
            let data = w.messages(data, &heads, Some(crc))?;
            heads.clear();
            let _ = spare.send((data, heads));
            if flush {
                w.flush()?;
            }
        }
        Job::Metadata(name, map) => w.metadata(&name, &map),
        Job::Flush { done } => {
            w.flush()?;
            if let Some(done) = done {
                let _ = done.send(());
            }
        }
    }
    Ok(())
}

/// Who compresses the chunks and writes the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WriterMode {
    /// A writer thread where this process may use two cores or more (`two_cores_available`);
    /// else inline.
    Auto,
    /// A writer thread: compression overlaps the simulation, at the cost of a second runnable
    /// thread.
    Thread,
    /// The calling thread, between ticks: no second thread (a little less CPU time; often,
    /// not always, faster where the other cores are busy).
    Inline,
}

impl WriterMode {
    /// `TAMP_RECORD_WRITER` = `auto` (also when unset or empty), `thread` or `inline`;
    /// anything else is an error.
    pub fn from_env() -> Result<WriterMode, RecordError> {
        match std::env::var_os("TAMP_RECORD_WRITER") {
            None => Ok(WriterMode::Auto),
            Some(v) => WriterMode::parse(&v.to_string_lossy()),
        }
    }

    /// `auto` (or empty), `thread` or `inline`.
    pub fn parse(value: &str) -> Result<WriterMode, RecordError> {
        match value {
            "" | "auto" => Ok(WriterMode::Auto),
            "thread" => Ok(WriterMode::Thread),
            "inline" => Ok(WriterMode::Inline),
            _ => Err(RecordError::WriterMode {
                value: value.to_string(),
            }),
        }
    }
}

/// Whether this process may use two cores or more (`WriterMode::Auto` then has a writer
/// thread).
///
/// Whether the other cores are free is not guessed: `/proc/loadavg` less this process's
/// running threads was tried, and this process's own pool workers (spinning after their last
/// job, or waking) made it pick the inline writer in about one run in ten on an idle machine,
/// while the reads cost about as much as the choice saved. On an idle 2-core machine the
/// writer thread wins (a one-world `tamp sim` recorded: 1.89x against 2.12x inline); with the
/// other core busy the two overlapped (2.04-2.53x inline, 1.99-2.52x with the thread;
/// `docs/recordings.md`).
pub fn two_cores_available() -> bool {
    std::thread::available_parallelism().is_ok_and(|n| n.get() >= 2)
}

/// The inline writer: the MCAP writer, and where it gives the batch buffers back.
struct Inline {
    mcap: Mcap,
    give_back: mpsc::Sender<(Vec<u8>, Vec<MessageAt>)>,
}

impl Recorder {
    /// Creates `path` and writes the static scene (road, stop regions, box) and the layout;
    /// the writer as `WriterMode::from_env()` says (by default `Auto`).
    pub fn create(path: impl AsRef<Path>, batch: &WorldBatch) -> Result<Recorder, RecordError> {
        Recorder::create_with(path, batch, WriterMode::from_env()?)
    }

    /// `create` with the writer chosen by `mode`.
    pub fn create_with(
        path: impl AsRef<Path>,
        batch: &WorldBatch,
        mode: WriterMode,
    ) -> Result<Recorder, RecordError> {
        let path = path.as_ref().to_path_buf();
        let io_err = |p: &Path| {
            let p = p.to_path_buf();
            move |source| RecordError::Io { path: p, source }
        };
        let file = create_file(&path).map_err(io_err(&path))?;
        let p = batch.params();
        let dt = p.dt;
        let opening = Opening {
            layout: p.layout.clone(),
            rules: batch
                .rules()
                .global
                .iter()
                .map(|t| t.source().to_string())
                .collect(),
            dt,
            speed_limit: p.speed_limit,
            seed: batch.seed(),
            worlds: batch.len(),
        };
        let (jobs, queue) = mpsc::sync_channel(QUEUE_JOBS);
        let (give_back, spare) = mpsc::channel();
        let (told, outcome) = mpsc::channel();
        let (hand, handed) = mpsc::sync_channel(1);
        // Buffers a finished recording left: one to fill now, the others as spares.
        let mut kept = std::mem::take(&mut lock_pool().buffers);
        let (data, heads) = kept
            .pop()
            .unwrap_or_else(|| (Vec::with_capacity(BATCH_BYTES), Vec::with_capacity(BATCH_HEADS)));
        let buffers = 1 + kept.len();
        for b in kept {
            let _ = give_back.send(b);
        }
        let threaded = match mode {
            WriterMode::Thread => true,
            WriterMode::Inline => false,
            WriterMode::Auto => two_cores_available(),
        };
        let (jobs, thread, inline) = if threaded {
            let thread = std::thread::Builder::new()
                .name("tamp-record".into())
                .spawn(move || write_jobs(handed, queue, give_back, told))
                .map_err(io_err(&path))?;
            let mcap = open_mcap(file).map_err(io_err(&path))?;
            let _ = hand.send(mcap);
            (Some(jobs), Some(thread), None)
        } else {
            drop((jobs, queue, hand, handed, told));
            let mut mcap = open_mcap(file).map_err(io_err(&path))?;
            let zstd = Mcap::compressor(lock_pool().writer.take()).map_err(io_err(&path))?;
            mcap.set_compressor(zstd);
            (None, None, Some(Inline { mcap, give_back }))
        };
        let first = write_opening(&opening);
        let mut rec = Recorder {
            path,
            jobs,
            spare,
            // The opening's buffer joins the batch buffers.
            buffers: buffers + 1,
            thread,
            inline,
            outcome,
            out: Gathered {
                data,
                heads,
                sequence: OPENING_MESSAGES,
            },
            text: Text::new(),
            dt,
            // Whole microseconds: the f32 dt 0.1 is 100 ms exactly, not 100.000001.
            dt_ns: (f64::from(dt) * 1e6).round() as u64 * 1000,
            views: Vec::with_capacity(tamp_engine::SLOTS),
            shown: None,
            head: Vec::with_capacity(64),
            last: None,
            had_path: false,
            plan_steps: 0,
            ticks: 0,
        };
        let crc = crc32fast::hash(&first.data);
        rec.job(Job::Messages {
            data: first.data,
            heads: first.heads,
            crc,
            flush: true,
        })?;
        Ok(rec)
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Ticks recorded so far.
    pub fn ticks(&self) -> u32 {
        self.ticks
    }

    /// Planning steps recorded so far.
    pub fn plan_steps(&self) -> u32 {
        self.plan_steps
    }

    /// Whether a writer thread writes the file (else the calling thread, inline).
    pub fn writer_thread(&self) -> bool {
        self.thread.is_some()
    }

    /// Hands a job to the writer thread, or does it inline; if the writer has stopped, its
    /// error.
    fn job(&mut self, job: Job) -> Result<(), RecordError> {
        if let Some(inline) = self.inline.as_mut() {
            let result = run_job(&mut inline.mcap, job, &inline.give_back);
            return result.map_err(|source| {
                // A failed writer writes nothing more (as a failed writer thread).
                self.inline = None;
                RecordError::Io {
                    path: self.path.clone(),
                    source,
                }
            });
        }
        let jobs = self.jobs.as_ref().ok_or_else(|| RecordError::Finished {
            path: self.path.clone(),
        })?;
        if jobs.send(job).is_ok() {
            return Ok(());
        }
        // The writer thread stopped: it failed.
        self.jobs = None;
        Err(self.join().err().unwrap_or_else(|| RecordError::Finished {
            path: self.path.clone(),
        }))
    }

    /// Hands the gathered messages to the writer thread, and with `flush` the order to close
    /// the chunk and write it out.
    fn send(&mut self, flush: bool) -> Result<(), RecordError> {
        if self.out.heads.is_empty() {
            if flush {
                return self.job(Job::Flush { done: None });
            }
            return Ok(());
        }
        let fresh = || (Vec::with_capacity(BATCH_BYTES), Vec::with_capacity(BATCH_HEADS));
        let (data, heads) = match self.spare.try_recv() {
            Ok(buffers) => buffers,
            Err(_) if self.buffers < BUFFERS => {
                self.buffers += 1;
                fresh()
            }
            // The writer thread gives a buffer back for every batch it takes (the chunk's old
            // one); it only hangs up when it stopped (the next job says why).
            Err(_) => self.spare.recv().unwrap_or_else(|_| fresh()),
        };
        let mut data = data;
        // The writer's first chunk buffer comes back without room.
        data.reserve(BATCH_BYTES);
        let data = std::mem::replace(&mut self.out.data, data);
        let heads = std::mem::replace(&mut self.out.heads, heads);
        let crc = crc32fast::hash(&data);
        self.job(Job::Messages {
            data,
            heads,
            crc,
            flush,
        })
    }

    /// Waits until the writer thread has stopped writing (it finished the file, or failed) and
    /// returns how. The thread itself is left to free its buffers and end on its own.
    fn join(&mut self) -> Result<(), RecordError> {
        let Some(thread) = self.thread.take() else {
            return Ok(());
        };
        match self.outcome.recv() {
            Ok(result) => result.map_err(|source| RecordError::Io {
                path: self.path.clone(),
                source,
            }),
            Err(_) => {
                let _ = thread.join();
                Err(RecordError::Io {
                    path: self.path.clone(),
                    source: std::io::Error::other("the recording's writer thread panicked"),
                })
            }
        }
    }

    /// Writes free-form run information (scenario, seed, planner settings...) at t = 0, on
    /// `/run/info` and as an MCAP metadata record named "tamp.run".
    pub fn record_info(&mut self, info: &[(&str, &str)]) -> Result<(), RecordError> {
        let map: BTreeMap<String, String> =
            info.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        // The message goes with the first batch of ticks; the metadata record follows the
        // first chunk (see `writer::Mcap::metadata`).
        self.out.put(Topic::Info, 0, &map);
        self.job(Job::Metadata("tamp.run".into(), map))
    }

    /// Records world `world`'s current state: the vehicles' scene, ego state and controls,
    /// every vehicle's predicates, the monitors, the reward terms and the running option; and
    /// the ego's planned path as a line when given. Call it after reset (tick 0) and after
    /// every step; a tick already recorded (a finished, frozen world) is skipped.
    pub fn record_tick(
        &mut self,
        batch: &WorldBatch,
        world: usize,
        running_option: Option<&str>,
        planned_path: Option<&[(f32, f32)]>,
    ) -> Result<(), RecordError> {
        let s = batch.status(world);
        if self.last == Some((s.episode, s.tick)) {
            return Ok(());
        }
        self.last = Some((s.episode, s.tick));
        let t_ns = u64::from(s.tick) * self.dt_ns;
        let time_s = s.tick as f32 * self.dt;
        let t = scene::Time::from_ns(t_ns);
        let mut views = std::mem::take(&mut self.views);
        views.clear();
        views.extend(batch.vehicles(world));
        self.head.clear();
        write_tick(&mut self.head, s.tick, time_s);
        let head = &self.head[..];
        let text = &self.text;

        // The vehicles' entities move with their frames: they are written again only when a
        // vehicle comes or goes (or changes kind).
        let same = self.shown.as_ref().is_some_and(|shown| {
            shown.len() == views.len() && shown.iter().zip(&views).all(|(s, v)| *s == (v.slot, v.kind))
        });
        if !same {
            let layout = &batch.params().layout;
            self.out.put(
                Topic::Vehicles,
                t_ns,
                &scene::vehicles_scene(layout, t, views.iter().copied()),
            );
            self.shown = Some(views.iter().map(|v| (v.slot, v.kind)).collect());
        }
        self.out.push(Topic::Transforms, t_ns, |out| {
            scene::write_vehicle_transforms(out, &text.transforms, t, views.iter().copied())
        });
        if planned_path.is_some() || self.had_path {
            self.out
                .put(Topic::Path, t_ns, &scene::path_scene(t, planned_path));
            self.had_path = planned_path.is_some();
        }
        let ego = views.iter().find(|v| v.slot == 0).copied();
        if let Some(ego) = &ego {
            self.out
                .push(Topic::Ego, t_ns, |out| write_ego(out, world, &s, head, ego));
        }
        self.out.push(Topic::VehicleStates, t_ns, |out| {
            write_vehicle_states(out, head, &views)
        });
        let ego_mask = ego.map_or(0, |v| v.mask);
        self.out.push(Topic::Predicates, t_ns, |out| {
            write_predicates(out, text, head, ego_mask, &views)
        });
        self.out.push(Topic::Ltl, t_ns, |out| {
            write_monitors(out, batch, world, head, running_option)
        });
        self.out.push(Topic::Reward, t_ns, |out| {
            write_reward(out, text, batch, world, &s, head)
        });
        let option_ticks = batch.option_ticks(world);
        self.out.push(Topic::Option, t_ns, |out| {
            write_option(out, head, running_option, option_ticks)
        });
        self.views = views;

        self.ticks += 1;
        if self.ticks.is_multiple_of(BATCH_TICKS) {
            self.send(self.ticks.is_multiple_of(FLUSH_TICKS))?;
        }
        Ok(())
    }

    /// Records one planning step's search tree at simulated time `time_s`.
    pub fn record_plan(&mut self, time_s: f64, tree: &TreeRecord) -> Result<(), RecordError> {
        let msg = TreeMsg {
            step: self.plan_steps,
            time_s,
            nodes: tree
                .nodes
                .iter()
                .enumerate()
                .map(|(id, n)| TreeNodeMsg {
                    id,
                    parent: n.parent,
                    option: &n.option,
                    visits: n.visits,
                    value: F(n.value),
                    terminal: n.terminal.as_deref(),
                })
                .collect(),
            chosen_path: &tree.chosen_path,
        };
        self.out.put(Topic::Tree, ns(time_s), &msg);
        self.plan_steps += 1;
        Ok(())
    }

    /// Closes the current chunk and flushes it to the file, and waits until it is there
    /// (`record_tick` does it every `FLUSH_TICKS` ticks without waiting).
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.send(false)?;
        let (done, wait) = mpsc::channel();
        self.job(Job::Flush { done: Some(done) })?;
        if wait.recv().is_ok() {
            return Ok(());
        }
        // The writer thread stopped before the flush: it failed.
        self.jobs = None;
        self.join()
    }

    /// Writes the summary and footer (the writer thread finishes and is joined). Dropping an
    /// unfinished recorder finishes it too (best effort, errors lost).
    pub fn finish(mut self) -> Result<(), RecordError> {
        self.send(false)?;
        if let Some(inline) = self.inline.take() {
            return finish_inline(inline).map_err(|source| RecordError::Io {
                path: self.path.clone(),
                source,
            });
        }
        if self.jobs.take().is_none() {
            return Err(RecordError::Finished {
                path: self.path.clone(),
            });
        }
        self.join()
    }
}

/// Finishes the file inline, and keeps the zstd context for the next recording.
fn finish_inline(mut inline: Inline) -> std::io::Result<()> {
    let result = inline.mcap.finish();
    if let Some(left) = inline.mcap.into_leftovers() {
        lock_pool().writer.get_or_insert(left);
    }
    result
}

impl Drop for Recorder {
    fn drop(&mut self) {
        let _ = self.send(false);
        if let Some(inline) = self.inline.take() {
            let _ = finish_inline(inline);
        }
        self.jobs = None;
        let _ = self.join();
        // The writer has given every buffer back: keep them for the next recording.
        let mut pool = lock_pool();
        let mut keep = |(mut data, mut heads): (Vec<u8>, Vec<MessageAt>)| {
            if pool.buffers.len() < BUFFERS && data.capacity() >= BATCH_BYTES {
                data.clear();
                heads.clear();
                pool.buffers.push((data, heads));
            }
        };
        keep((
            std::mem::take(&mut self.out.data),
            std::mem::take(&mut self.out.heads),
        ));
        while let Ok(b) = self.spare.try_recv() {
            keep(b);
        }
    }
}

#[cfg(test)]
mod tests {
    //! The hand-written per-tick messages against their `serde` definitions (the messages as
    //! `serde_json` wrote them before): byte for byte, every tick of several episodes.

    use super::*;
    use serde::ser::SerializeMap;
    use std::sync::Arc;
    use tamp_engine::{AutoReset, EngineConfig, ScenarioSet, TrafficScenario};

    /// A predicate mask as `{name: bool}` in `Predicate::ALL` order.
    struct Preds(u32);

    impl Serialize for Preds {
        fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            let mut m = s.serialize_map(Some(Predicate::ALL.len()))?;
            for p in Predicate::ALL {
                m.serialize_entry(p.name(), &p.holds(self.0))?;
            }
            m.end()
        }
    }

    /// Reward terms as `{name: value}` in `REWARD_TERMS` order.
    struct Terms<'a>(&'a [f32]);

    impl Serialize for Terms<'_> {
        fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            let mut m = s.serialize_map(Some(REWARD_TERMS.len()))?;
            for (name, v) in REWARD_TERMS.iter().zip(self.0) {
                m.serialize_entry(name, &F(*v))?;
            }
            m.end()
        }
    }

    #[derive(Serialize)]
    struct EgoMsg {
        tick: u32,
        time_s: f32,
        world: usize,
        world_index: u64,
        x: f32,
        y: f32,
        theta: f32,
        v: f32,
        psi: f32,
        cx: f32,
        cy: f32,
        lane: u8,
        v_ref: f32,
        a: f32,
        psi_dot: f32,
        reward: F,
        episode_return: F,
        done: bool,
        reason: &'static str,
    }

    #[derive(Serialize)]
    struct VehicleState {
        slot: usize,
        kind: &'static str,
        cx: f32,
        cy: f32,
        theta: f32,
        v: f32,
    }

    #[derive(Serialize)]
    struct VehiclesMsg {
        tick: u32,
        time_s: f32,
        vehicles: Vec<VehicleState>,
    }

    #[derive(Serialize)]
    struct VehiclePreds {
        slot: usize,
        kind: &'static str,
        predicates: Preds,
    }

    #[derive(Serialize)]
    struct PredicatesMsg {
        tick: u32,
        time_s: f32,
        ego: Preds,
        vehicles: Vec<VehiclePreds>,
    }

    #[derive(Serialize)]
    struct RuleMsg {
        index: usize,
        state: u8,
        verdict: &'static str,
    }

    #[derive(Serialize)]
    struct OptionMonitorMsg<'a> {
        option: &'a str,
        state: u8,
        violated: bool,
    }

    #[derive(Serialize)]
    struct MonitorsMsg<'a> {
        tick: u32,
        time_s: f32,
        rules: Vec<RuleMsg>,
        option: Option<OptionMonitorMsg<'a>>,
    }

    #[derive(Serialize)]
    struct RewardMsg<'a> {
        tick: u32,
        time_s: f32,
        terms: Terms<'a>,
        weighted: Terms<'a>,
        reward: F,
        episode_return: F,
    }

    #[derive(Serialize)]
    struct OptionMsg<'a> {
        tick: u32,
        time_s: f32,
        option: Option<&'a str>,
        option_ticks: u32,
    }

    /// The messages of one tick as `serde_json` writes the reference structs.
    fn reference(batch: &WorldBatch, world: usize, running_option: Option<&str>) -> Vec<Vec<u8>> {
        let s = batch.status(world);
        let time_s = s.tick as f32 * batch.params().dt;
        let t = scene::Time::from_ns(u64::from(s.tick) * 100_000_000);
        let p = batch.params();
        let mut out = vec![serde_json::to_vec(&scene::vehicle_transforms(t, batch.vehicles(world))).unwrap()];
        let mut vehicles = Vec::new();
        let mut states = Vec::new();
        let mut ego_mask = 0;
        for v in batch.vehicles(world) {
            if v.slot == 0 {
                ego_mask = v.mask;
                out.push(
                    serde_json::to_vec(&EgoMsg {
                        tick: s.tick,
                        time_s,
                        world,
                        world_index: s.world_index,
                        x: v.px,
                        y: v.py,
                        theta: v.theta,
                        v: v.v,
                        psi: v.psi,
                        cx: v.cx,
                        cy: v.cy,
                        lane: v.lane,
                        v_ref: s.v_ref,
                        a: v.acc,
                        psi_dot: v.steer_rate,
                        reward: F(s.last_reward),
                        episode_return: F(s.episode_return),
                        done: s.done,
                        reason: s.reason.name(),
                    })
                    .unwrap(),
                );
            }
            states.push(VehicleState {
                slot: v.slot,
                kind: scene::kind_name(v.kind),
                cx: v.cx,
                cy: v.cy,
                theta: v.theta,
                v: v.v,
            });
            if v.slot != 0 {
                vehicles.push(VehiclePreds {
                    slot: v.slot,
                    kind: scene::kind_name(v.kind),
                    predicates: Preds(v.mask),
                });
            }
        }
        out.push(
            serde_json::to_vec(&VehiclesMsg {
                tick: s.tick,
                time_s,
                vehicles: states,
            })
            .unwrap(),
        );
        out.push(
            serde_json::to_vec(&PredicatesMsg {
                tick: s.tick,
                time_s,
                ego: Preds(ego_mask),
                vehicles,
            })
            .unwrap(),
        );
        let states = batch.monitor_states(world);
        let rules = batch
            .rules()
            .global
            .iter()
            .enumerate()
            .map(|(i, table)| RuleMsg {
                index: i,
                state: states[i],
                verdict: table.verdict(states[i]).as_str(),
            })
            .collect();
        let option = running_option.map(|name| OptionMonitorMsg {
            option: name,
            state: states[MAX_MONITORS - 1],
            violated: batch.option_violated(world),
        });
        out.push(
            serde_json::to_vec(&MonitorsMsg {
                tick: s.tick,
                time_s,
                rules,
                option,
            })
            .unwrap(),
        );
        let terms = batch.reward_terms(world);
        let mut weighted = [0.0f32; REWARD_TERMS.len()];
        for (i, w) in weighted.iter_mut().enumerate() {
            *w = -p.weights[i] * terms[i] * terms[i];
        }
        out.push(
            serde_json::to_vec(&RewardMsg {
                tick: s.tick,
                time_s,
                terms: Terms(&terms),
                weighted: Terms(&weighted),
                reward: F(s.last_reward),
                episode_return: F(s.episode_return),
            })
            .unwrap(),
        );
        out.push(
            serde_json::to_vec(&OptionMsg {
                tick: s.tick,
                time_s,
                option: running_option,
                option_ticks: batch.option_ticks(world),
            })
            .unwrap(),
        );
        out
    }

    /// The same messages from the hand-written writers `record_tick` uses.
    fn written(text: &Text, batch: &WorldBatch, world: usize, running_option: Option<&str>) -> Vec<Vec<u8>> {
        let s = batch.status(world);
        let time_s = s.tick as f32 * batch.params().dt;
        let t = scene::Time::from_ns(u64::from(s.tick) * 100_000_000);
        let views: Vec<VehicleView> = batch.vehicles(world).collect();
        let mut head = Vec::new();
        write_tick(&mut head, s.tick, time_s);
        let mut out = vec![Vec::new()];
        scene::write_vehicle_transforms(&mut out[0], &text.transforms, t, views.iter().copied());
        let ego = views.iter().find(|v| v.slot == 0);
        if let Some(ego) = ego {
            let mut m = Vec::new();
            write_ego(&mut m, world, &s, &head, ego);
            out.push(m);
        }
        let mut m = Vec::new();
        write_vehicle_states(&mut m, &head, &views);
        out.push(m);
        let mut m = Vec::new();
        write_predicates(&mut m, text, &head, ego.map_or(0, |v| v.mask), &views);
        out.push(m);
        let mut m = Vec::new();
        write_monitors(&mut m, batch, world, &head, running_option);
        out.push(m);
        let mut m = Vec::new();
        write_reward(&mut m, text, batch, world, &s, &head);
        out.push(m);
        let mut m = Vec::new();
        write_option(&mut m, &head, running_option, batch.option_ticks(world));
        out.push(m);
        out
    }

    #[test]
    fn hand_written_messages_are_the_serde_messages() {
        let cfg = EngineConfig::default();
        let set = ScenarioSet::default();
        let mut compared = 0;
        for (scenario, seed) in [("stopped-car", 3), ("no-stopped-car", 2), ("full-task", 5)] {
            let sc = Arc::new(TrafficScenario::new(set.get(scenario).unwrap().clone()));
            let mut batch = WorldBatch::new(&cfg, sc, 9, seed, AutoReset::Disabled).unwrap();
            let text = Text::new();
            for tick in 0..cfg.max_ticks() {
                for world in [0, 4, 8] {
                    let option = (tick % 3 == 0).then_some("default");
                    let (a, b) = (
                        reference(&batch, world, option),
                        written(&text, &batch, world, option),
                    );
                    assert_eq!(a.len(), b.len());
                    for (a, b) in a.iter().zip(&b) {
                        assert_eq!(
                            String::from_utf8_lossy(a),
                            String::from_utf8_lossy(b),
                            "{scenario} world {world} tick {tick}"
                        );
                        compared += 1;
                    }
                }
                if (0..batch.len()).all(|w| batch.status(w).done) {
                    break;
                }
                batch.step(None);
            }
        }
        assert!(compared > 1000, "{compared} messages compared");
    }

    #[test]
    fn writer_modes_parse_and_a_typo_is_an_error() {
        assert_eq!(WriterMode::parse("").unwrap(), WriterMode::Auto);
        assert_eq!(WriterMode::parse("auto").unwrap(), WriterMode::Auto);
        assert_eq!(WriterMode::parse("thread").unwrap(), WriterMode::Thread);
        assert_eq!(WriterMode::parse("inline").unwrap(), WriterMode::Inline);
        let e = WriterMode::parse("inlin").unwrap_err().to_string();
        assert!(
            e.contains("TAMP_RECORD_WRITER=\"inlin\"") && e.contains("inline"),
            "{e}"
        );
    }

    #[test]
    fn the_embedded_foxglove_schemas_are_the_official_documents() {
        for (text, compact, title) in [
            (
                SCENE_UPDATE_SCHEMA,
                &SCENE_UPDATE_COMPACT[..],
                "foxglove.SceneUpdate",
            ),
            (
                FRAME_TRANSFORMS_SCHEMA,
                &FRAME_TRANSFORMS_COMPACT[..],
                "foxglove.FrameTransforms",
            ),
        ] {
            let official: serde_json::Value = serde_json::from_str(text).unwrap();
            let parsed: serde_json::Value = serde_json::from_slice(compact).unwrap();
            assert_eq!(official, parsed);
            assert_eq!(official["title"], title);
            assert!(compact.len() < text.len() * 7 / 10, "{title}");
            assert!(!compact.contains(&b'\n'));
        }
    }
}
