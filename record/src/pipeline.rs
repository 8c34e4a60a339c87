//! The recorder's pipeline: batches of message records handed to a writer thread (or written
//! inline) that compresses them as chunks and writes the MCAP file; the buffers and zstd
//! context a process keeps for its next recording.

use super::*;

/// What the recorder's writer thread is asked to do, in order.
pub(super) enum Job {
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

/// Messages written but not yet handed to the writer thread.
pub(super) struct Gathered {
    /// MCAP message records, back to back (the records of the chunk to be).
    pub(super) data: Vec<u8>,
    pub(super) heads: Vec<MessageAt>,
    pub(super) sequence: u32,
}

impl Gathered {
    /// Adds a message whose JSON `write` appends, as a whole MCAP message record.
    pub(super) fn push(&mut self, topic: Topic, log_ns: u64, write: impl FnOnce(&mut Vec<u8>)) {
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
    pub(super) fn put<T: Serialize>(&mut self, topic: Topic, log_ns: u64, msg: &T) {
        self.push(topic, log_ns, |out| {
            serde_json::to_writer(out, msg).expect("recording messages serialise")
        });
    }
}

/// Ticks per batch handed to the writer thread (a divisor of `FLUSH_TICKS`): a whole chunk, so
/// that the batch becomes the chunk without a copy and the threads meet once per chunk.
pub(super) const BATCH_TICKS: u32 = FLUSH_TICKS;

/// The room a batch starts with: `BATCH_TICKS` ticks of 2 to 4.5 KB (a buffer grows when it
/// must; doubling would copy it).
pub(super) const BATCH_BYTES: usize = 96 * 1024;
pub(super) const BATCH_HEADS: usize = 10 * BATCH_TICKS as usize;

/// Batch buffers a recorder uses at most: one being filled, one queued, one the writer thread
/// is compressing. Where the writer lags, the recorder waits for a buffer back rather than
/// touch fresh memory (page faults cost both threads, and on two cores the writer needs the
/// time anyway).
pub(super) const BUFFERS: usize = 3;

/// Jobs the writer thread may lag behind before the recorder waits for it (the batch buffers,
/// `BUFFERS`, bound the batches in flight; this the metadata and flush orders besides).
pub(super) const QUEUE_JOBS: usize = 8;

/// Opens the MCAP file on `file`: header, and the schemas and channels (in `Topic` order).
pub(super) fn open_mcap(file: File) -> std::io::Result<Mcap> {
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
pub(super) fn write_jobs(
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
pub(super) struct Pool {
    pub(super) buffers: Vec<(Vec<u8>, Vec<MessageAt>)>,
    pub(super) writer: Option<writer::Leftovers>,
}

pub(super) static POOL: std::sync::Mutex<Pool> = std::sync::Mutex::new(Pool {
    buffers: Vec::new(),
    writer: None,
});

pub(super) fn lock_pool() -> std::sync::MutexGuard<'static, Pool> {
    POOL.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The first chunk, of its own: `/world/layout` and `/scene/road` (the schemas and channels
/// precede it, outside the chunks). The calling thread writes it while the writer thread
/// starts and makes its zstd context, and hands it over at once: the writer compresses it
/// while the first ticks are simulated (a first compression is slow: code and memory that
/// nothing else touched).
pub(super) struct Opening {
    pub(super) layout: Layout,
    pub(super) rules: Vec<String>,
    pub(super) dt: f32,
    pub(super) speed_limit: f32,
    pub(super) seed: u64,
    pub(super) worlds: usize,
}

/// Room for the opening chunk's messages (the road is about 6 KB).
pub(super) const OPENING_BYTES: usize = 16 * 1024;

/// Messages of the opening chunk (their sequence numbers come first).
pub(super) const OPENING_MESSAGES: u32 = 2;

pub(super) fn write_opening(o: &Opening) -> Gathered {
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

pub(super) fn run_jobs(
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
pub(super) fn run_job(
    w: &mut Mcap,
    job: Job,
    spare: &mpsc::Sender<(Vec<u8>, Vec<MessageAt>)>,
) -> std::io::Result<()> {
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
pub(super) struct Inline {
    pub(super) mcap: Mcap,
    pub(super) give_back: mpsc::Sender<(Vec<u8>, Vec<MessageAt>)>,
}

/// Finishes the file inline, and keeps the zstd context for the next recording.
pub(super) fn finish_inline(mut inline: Inline) -> std::io::Result<()> {
    let result = inline.mcap.finish();
    if let Some(left) = inline.mcap.into_leftovers() {
        lock_pool().writer.get_or_insert(left);
    }
    result
}
