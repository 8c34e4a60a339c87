//! tamp-record: recordings of the road world and its pictures. A recording is one world's
//! episode as an MCAP file that Foxglove (and every MCAP reader) opens; `read` reads one back,
//! `draw` and `picture` make the top-down pictures (`tamp render`, the Python frames). The crate
//! knows the engine only; the planner reports its search trees as `TreeRecord`s.
//!
//! ```no_run
//! # fn main() -> Result<(), tamp_record::RecordError> {
//! # let batch: tamp_engine::WorldBatch = unimplemented!();
//! use tamp_record::Recorder;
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
//! index and footer. Long loops that record should stop when their cancellation flag (the
//! planner's `tamp::cancel::Cancel`, set by the command line's signal handler) says so, then
//! `finish`. The period stays 20 ticks (2 s simulated), not worth a longer window lost to a
//! kill in a `tamp plan`, where 2 s simulated is two searches of wall time.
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
pub mod figures;
mod font;
mod json;
mod messages;
pub mod picture;
mod pipeline;
mod read;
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

pub use pipeline::{WriterMode, two_cores_available};
pub use read::{LayoutInfo, ReadError, Recording, TickFrame, VehicleFrame};

use messages::*;
use pipeline::*;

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
mod tests;
