//! Recordings: written through the library and `tamp sim --record`, read back with the `mcap`
//! crate (channels, schemas, counts, the scene of tick t against the world of tick t), checked
//! with Python's official readers when available (cut short: tests/record_interrupted.rs).

mod common;

use common::record::{batch, check_indexes, temp};
use common::tamp;

use std::collections::BTreeMap;
use std::path::Path;

use tamp::record::{self, Recorder, Recording, TreeNode, TreeRecord, WriterMode, topics};
use tamp_engine::{EngineConfig, Kind, WorldBatch};

/// (slot, kind, cx, cy, theta, v) of every vehicle of world w.
type Snapshot = Vec<(usize, Kind, f32, f32, f32, f32)>;

fn snapshot(b: &WorldBatch, w: usize) -> Snapshot {
    b.vehicles(w)
        .map(|v| (v.slot, v.kind, v.cx, v.cy, v.theta, v.v))
        .collect()
}

/// The (slot, kind) of a snapshot's vehicles: what `/scene/vehicles` shows.
fn cast(s: &Snapshot) -> Vec<(usize, Kind)> {
    s.iter().map(|v| (v.0, v.1)).collect()
}

fn close(a: &serde_json::Value, b: f32) -> bool {
    a.as_f64().is_some_and(|a| (a as f32 - b).abs() < 1e-4)
}

fn tree() -> TreeRecord {
    let node = |parent, option: &str, visits, value, terminal: Option<&str>| TreeNode {
        parent,
        option: option.into(),
        visits,
        value,
        terminal: terminal.map(str::to_string),
    };
    TreeRecord {
        nodes: vec![
            node(None, "root", 10, 12.0, None),
            node(Some(0), "default", 6, 30.0, None),
            node(Some(0), "left", 4, -150.0, Some("collision")),
            node(Some(1), "stop", 5, 200.0, Some("goal")),
            node(Some(1), "pass", 1, f32::NAN, None),
        ],
        chosen_path: vec![0, 1, 3],
    }
}

/// Records world 1 of a 3-world batch through the library, with a planned path on even ticks
/// and a tree every 10 ticks; returns the file and the world state of every recorded tick.
fn record_library(path: &Path) -> (Vec<Snapshot>, usize) {
    record_library_with(path, WriterMode::Auto)
}

fn record_library_with(path: &Path, mode: WriterMode) -> (Vec<Snapshot>, usize) {
    let mut b = batch("stopped-car", 3, 3);
    let w = 1;
    let mut rec = Recorder::create_with(path, &b, mode).expect("create");
    assert_eq!(
        rec.writer_thread(),
        match mode {
            WriterMode::Thread => true,
            WriterMode::Inline => false,
            WriterMode::Auto => record::two_cores_available(),
        }
    );
    rec.record_info(&[("scenario", "stopped-car"), ("seed", "3")])
        .expect("info");
    let mut states = Vec::new();
    let mut plans = 0;
    // Up to the 60 s limit (600 ticks): the manual ego may stop behind the stopped car and
    // wait there until the time limit ends the episode.
    for t in 0..=b.config().max_ticks() + 1 {
        if t > 0 {
            b.step(None);
        }
        let ego = b.vehicle(w, 0).expect("ego");
        let path: Vec<(f32, f32)> = (0..5).map(|k| (ego.cx + 3.0 * k as f32, ego.cy)).collect();
        let before = rec.ticks();
        rec.record_tick(&b, w, Some("default"), (t % 2 == 0).then_some(&path[..]))
            .expect("tick");
        if rec.ticks() > before {
            states.push(snapshot(&b, w));
        }
        if t % 10 == 0 && !b.status(w).done {
            rec.record_plan(f64::from(b.status(w).tick) * 0.1, &tree())
                .expect("plan");
            plans += 1;
        }
        if b.status(w).done {
            // A frozen world: further ticks are not recorded twice.
            rec.record_tick(&b, w, None, None).expect("tick");
            break;
        }
    }
    rec.finish().expect("finish");
    (states, plans)
}

#[test]
fn the_writer_thread_and_the_inline_writer_write_the_same_file() {
    let (a, b) = (temp("thread.mcap"), temp("inline.mcap"));
    let (sa, pa) = record_library_with(&a, WriterMode::Thread);
    let (sb, pb) = record_library_with(&b, WriterMode::Inline);
    assert_eq!((sa.len(), pa), (sb.len(), pb));
    let (a, b) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert!(a.len() > 10_000);
    assert!(a == b, "{} vs {} bytes", a.len(), b.len());
}

#[test]
fn library_recording_reads_back_with_the_mcap_crate() {
    let path = temp("library.mcap");
    let (states, plans) = record_library(&path);
    let ticks = states.len();
    assert!(ticks > 5, "too short an episode: {ticks}");
    let bytes = std::fs::read(&path).expect("read");

    // Summary: schemas, channels, counts.
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("has summary");
    let mut by_topic = BTreeMap::new();
    for (id, ch) in &summary.channels {
        let schema = ch.schema.as_ref().expect("every channel has a schema");
        assert_eq!(ch.message_encoding, "json", "{}", ch.topic);
        assert_eq!(schema.encoding, "jsonschema", "{}", ch.topic);
        by_topic.insert(ch.topic.clone(), (*id, schema.name.clone(), schema.data.to_vec()));
    }
    let expected: BTreeMap<&str, &str> = [
        (topics::ROAD, "foxglove.SceneUpdate"),
        (topics::VEHICLES, "foxglove.SceneUpdate"),
        (topics::TRANSFORMS, "foxglove.FrameTransforms"),
        (topics::PLANNED_PATH, "foxglove.SceneUpdate"),
        (topics::LAYOUT, "tamp.Layout"),
        (topics::INFO, "tamp.RunInfo"),
        (topics::EGO, "tamp.EgoState"),
        (topics::VEHICLE_STATES, "tamp.Vehicles"),
        (topics::PREDICATES, "tamp.Predicates"),
        (topics::LTL, "tamp.Monitors"),
        (topics::REWARD, "tamp.Reward"),
        (topics::OPTION, "tamp.Option"),
        (topics::TREE, "tamp.SearchTree"),
    ]
    .into_iter()
    .collect();
    for (topic, schema) in &expected {
        let (_, name, data) = by_topic
            .get(*topic)
            .unwrap_or_else(|| panic!("no channel {topic}"));
        assert_eq!(name, schema, "{topic}");
        let parsed: serde_json::Value = serde_json::from_slice(data).expect("schema is JSON");
        let official = match *schema {
            "foxglove.SceneUpdate" => Some(record::SCENE_UPDATE_SCHEMA),
            "foxglove.FrameTransforms" => Some(record::FRAME_TRANSFORMS_SCHEMA),
            _ => None,
        };
        if let Some(official) = official {
            let official: serde_json::Value = serde_json::from_str(official).unwrap();
            assert_eq!(
                parsed, official,
                "{topic}: the official schema, as a JSON document"
            );
        }
        assert_eq!(parsed["title"], *schema);
    }
    assert_eq!(by_topic.len(), expected.len());
    let stats = summary.stats.as_ref().expect("statistics");
    let count = |topic: &str| {
        stats
            .channel_message_counts
            .get(&by_topic[topic].0)
            .copied()
            .unwrap_or(0)
    };
    for topic in [
        topics::TRANSFORMS,
        topics::EGO,
        topics::VEHICLE_STATES,
        topics::PREDICATES,
        topics::LTL,
        topics::REWARD,
        topics::OPTION,
    ] {
        assert_eq!(count(topic), ticks as u64, "{topic}");
    }
    // The vehicles' entities: at tick 0, then whenever a vehicle came or went.
    let changes = 1 + states.windows(2).filter(|w| cast(&w[0]) != cast(&w[1])).count();
    assert_eq!(count(topics::VEHICLES), changes as u64);
    assert!(
        changes >= 2,
        "the episode sees a vehicle leave: {changes} scene updates"
    );
    assert!(changes < ticks / 2, "{changes} scene updates in {ticks} ticks");
    assert_eq!(count(topics::ROAD), 1);
    assert_eq!(count(topics::LAYOUT), 1);
    assert_eq!(count(topics::INFO), 1);
    assert_eq!(count(topics::TREE), plans as u64);
    // The path channel: every even tick, plus the removal on each odd tick after one.
    assert_eq!(count(topics::PLANNED_PATH), ticks as u64);
    assert!(summary.chunk_indexes.len() >= ticks / record::FLUSH_TICKS as usize);

    // The file's own indexes: every chunk's CRC holds, every message index entry leads to its
    // message, the indexes hold every message once, and the run info is found by its index.
    check_indexes(&bytes, &summary);
    assert_eq!(summary.metadata_indexes.len(), 1);
    let info = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).expect("metadata");
    assert_eq!(info.name, "tamp.run");
    assert_eq!(info.metadata["scenario"], "stopped-car");

    // Every message, in order: the scene of tick t is the world of tick t.
    let mut scenes = Vec::new();
    let mut transforms = Vec::new();
    let mut vehicles = Vec::new();
    let mut ego = Vec::new();
    let mut preds = Vec::new();
    let mut ltl = Vec::new();
    let mut layout = None;
    for m in mcap::MessageStream::new(&bytes).expect("stream") {
        let m = m.expect("message");
        let v: serde_json::Value = serde_json::from_slice(&m.data).expect("JSON message");
        match m.channel.topic.as_str() {
            t if t == topics::VEHICLES => scenes.push((m.log_time, v)),
            t if t == topics::TRANSFORMS => transforms.push((m.log_time, v)),
            t if t == topics::VEHICLE_STATES => vehicles.push(v),
            t if t == topics::EGO => ego.push(v),
            t if t == topics::PREDICATES => preds.push(v),
            t if t == topics::LTL => ltl.push(v),
            t if t == topics::LAYOUT => layout = Some(v),
            _ => {}
        }
    }
    scenes.sort_by_key(|s| s.0);
    transforms.sort_by_key(|s| s.0);
    assert_eq!(transforms.len(), ticks);
    for (t, ((log_time, tf), state)) in transforms.iter().zip(&states).enumerate() {
        assert_eq!(*log_time, t as u64 * 100_000_000, "log time = tick x dt in ns");
        // The vehicles' entities shown at tick t: the last scene update at or before it.
        let shown = scenes
            .iter()
            .rev()
            .find(|(at, _)| at <= log_time)
            .map(|(_, scene)| scene)
            .unwrap_or_else(|| panic!("tick {t}: no vehicles scene yet"));
        assert_eq!(shown["deletions"][0]["type"], 1, "each update replaces the last");
        let entities = shown["entities"].as_array().expect("entities");
        assert_eq!(entities.len(), state.len(), "tick {t}: one entity per vehicle");
        let tfs = tf["transforms"].as_array().expect("transforms");
        assert_eq!(tfs.len(), state.len(), "tick {t}: one transform per vehicle");
        for ((e, tr), &(slot, kind, cx, cy, theta, _)) in entities.iter().zip(tfs).zip(state) {
            let frame = format!("vehicle/{slot}");
            assert_eq!(e["id"], frame);
            assert_eq!(e["frame_id"], frame);
            assert_eq!(e["frame_locked"], true);
            let cube = &e["cubes"][0];
            let p = &cube["pose"]["position"];
            assert!(
                close(&p["x"], 0.0) && close(&p["y"], 0.0),
                "the cube sits on its frame's origin"
            );
            assert!(close(&cube["size"]["x"], 4.0) && close(&cube["size"]["y"], 1.8));
            let want = if kind == Kind::Ego {
                record::scene::EGO
            } else if kind == Kind::Parked {
                record::scene::PARKED
            } else {
                record::scene::TRAFFIC
            };
            assert!(close(&cube["color"]["b"], want.b) && close(&cube["color"]["r"], want.r));
            // The frame: the footprint centre and heading of tick t.
            assert_eq!(tr["parent_frame_id"], "world");
            assert_eq!(tr["child_frame_id"], frame);
            assert_eq!(tr["timestamp"]["sec"], t as u64 / 10);
            assert_eq!(tr["timestamp"]["nsec"], (t as u64 % 10) * 100_000_000);
            let (p, q) = (&tr["translation"], &tr["rotation"]);
            assert!(
                close(&p["x"], cx) && close(&p["y"], cy) && close(&p["z"], 0.0),
                "tick {t} slot {slot}: {p} vs ({cx}, {cy})"
            );
            assert!(close(&q["z"], (0.5 * theta).sin()) && close(&q["w"], (0.5 * theta).cos()));
            assert!(close(&q["x"], 0.0) && close(&q["y"], 0.0));
        }
    }
    for (at, _) in &scenes {
        let t = (at / 100_000_000) as usize;
        assert!(
            t == 0 || cast(&states[t]) != cast(&states[t - 1]),
            "a scene update at tick {t} without a change"
        );
    }
    // Every vehicle's state per tick.
    assert_eq!(vehicles.len(), ticks);
    for (t, (m, state)) in vehicles.iter().zip(&states).enumerate() {
        assert_eq!(m["tick"], t as u64);
        let vs = m["vehicles"].as_array().expect("vehicles");
        assert_eq!(vs.len(), state.len());
        for (v, &(slot, kind, cx, cy, theta, speed)) in vs.iter().zip(state) {
            assert_eq!(v["slot"], slot);
            assert_eq!(v["kind"], record::scene::kind_name(kind));
            assert!(close(&v["cx"], cx) && close(&v["cy"], cy) && close(&v["theta"], theta));
            assert!(close(&v["v"], speed), "tick {t} slot {slot}");
        }
    }
    // Ego state, predicates and monitors per tick.
    for (t, (e, state)) in ego.iter().zip(&states).enumerate() {
        assert_eq!(e["tick"], t as u64);
        assert!((e["cx"].as_f64().unwrap() as f32 - state[0].2).abs() < 1e-4);
    }
    let names: Vec<&str> = tamp_engine::Predicate::ALL.iter().map(|p| p.name()).collect();
    for p in &preds {
        let ego = p["ego"].as_object().expect("ego predicates");
        assert_eq!(
            ego.keys().map(String::as_str).collect::<Vec<_>>().len(),
            names.len()
        );
        for n in &names {
            assert!(ego[*n].is_boolean(), "{n}");
        }
        let others = p["vehicles"].as_array().unwrap();
        let t = p["tick"].as_u64().unwrap() as usize;
        assert_eq!(
            others.len(),
            states[t].len() - 1,
            "tick {t}: every vehicle but the ego"
        );
        for (v, s) in others.iter().zip(&states[t][1..]) {
            assert_eq!(v["slot"], s.0);
            assert_eq!(v["predicates"].as_object().unwrap().len(), names.len());
        }
    }
    // The rules' formulas are in the layout, once; each tick's monitors refer to them by index.
    let rules = EngineConfig::default().rules.global;
    let layout = layout.expect("layout");
    assert_eq!(layout["rules"].as_array().unwrap().len(), rules.len());
    for m in &ltl {
        let r = m["rules"].as_array().unwrap();
        assert_eq!(r.len(), rules.len());
        for (i, f) in rules.iter().enumerate() {
            assert_eq!(r[i]["index"], i);
            assert_eq!(
                layout["rules"][r[i]["index"].as_u64().unwrap() as usize],
                f.as_str()
            );
            assert!(["accept", "reject", "undecided"].contains(&r[i]["verdict"].as_str().unwrap()));
        }
        assert_eq!(m["option"]["option"], "default");
    }
    let last = ego.last().unwrap();
    assert_eq!(last["done"], true);

    // The project's own reader agrees.
    let rec = Recording::open(&path).expect("open");
    assert!(rec.truncated.is_none());
    assert_eq!(rec.frames.len(), ticks);
    assert_eq!(rec.trees.len(), plans);
    assert_eq!(rec.trees[0].1.nodes.len(), 5);
    assert_eq!(rec.trees[0].1.chosen_path, vec![0, 1, 3]);
    assert!(rec.trees[0].1.nodes[4].value.is_nan());
    assert_eq!(rec.frames[0].planned_path.as_ref().map(Vec::len), Some(5));
    assert_eq!(rec.frames[1].planned_path, None);
    assert_eq!(rec.info["scenario"], "stopped-car");
}

#[test]
fn sim_record_and_render_end_to_end() {
    let path = temp("sim.mcap");
    let out = tamp()
        .args([
            "sim",
            "--scenario",
            "stopped-car",
            "--seed",
            "3",
            "--worlds",
            "2",
            "--record-world",
            "1",
        ])
        .arg("--record")
        .arg(&path)
        .output()
        .expect("run tamp");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rec = Recording::open(&path).expect("open");
    assert!(!rec.frames.is_empty());
    assert_eq!(rec.info["world"], "1");
    // The recording matches a replay of the same world through the library.
    let mut b = batch("stopped-car", 3, 2);
    for (t, fr) in rec.frames.iter().enumerate() {
        if t > 0 {
            b.step(None);
        }
        let want = snapshot(&b, 1);
        assert_eq!(fr.vehicles.len(), want.len(), "tick {t}");
        for (v, w) in fr.vehicles.iter().zip(&want) {
            assert_eq!(v.slot, w.0);
            assert!((v.cx - w.2).abs() < 1e-4 && (v.cy - w.3).abs() < 1e-4, "tick {t}");
        }
    }
    assert!(b.status(1).done);

    for out_name in ["episode.png", "episode.svg"] {
        let fig = temp(out_name);
        let o = tamp()
            .arg("render")
            .arg(&path)
            .arg("--out")
            .arg(&fig)
            .output()
            .expect("render");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(std::fs::metadata(&fig).expect("picture").len() > 1000);
    }
    // A tree picture from a library recording.
    let lib = temp("for-tree.mcap");
    record_library(&lib);
    let fig = temp("tree.png");
    let o = tamp()
        .arg("render")
        .arg(&lib)
        .args(["--tree", "0", "--out"])
        .arg(&fig)
        .output()
        .expect("render");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // No such planning step: bad input.
    let o = tamp()
        .arg("render")
        .arg(&path)
        .args(["--tree", "0", "--out"])
        .arg(&fig)
        .output()
        .expect("render");
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn bad_recordings_are_bad_input() {
    let fig = temp("never.png");
    let missing = temp("missing.mcap");
    let o = tamp()
        .arg("render")
        .arg(&missing)
        .arg("--out")
        .arg(&fig)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.mcap"));
    // A damaged chunk (one byte of its compressed data flipped) fails its CRC: an error
    // naming it, never frames decoded from garbage.
    let good = temp("crc.mcap");
    record_library(&good);
    let mut bytes = std::fs::read(&good).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let last = summary.chunk_indexes.last().unwrap();
    let at = (last.chunk_start_offset + last.chunk_length / 2) as usize;
    bytes[at] ^= 0x01;
    let damaged = temp("damaged.mcap");
    std::fs::write(&damaged, &bytes).unwrap();
    let o = tamp()
        .arg("render")
        .arg(&damaged)
        .arg("--out")
        .arg(&fig)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("damaged.mcap") && err.contains("damaged chunk"),
        "{err}"
    );
    let junk = temp("junk.mcap");
    std::fs::write(&junk, b"this is not an mcap file at all").unwrap();
    let o = tamp()
        .arg("render")
        .arg(&junk)
        .arg("--out")
        .arg(&fig)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("junk.mcap") && err.contains("not an MCAP"), "{err}");
    // Only the magic: not a tamp recording.
    let magic = temp("magic.mcap");
    std::fs::write(&magic, mcap::MAGIC).unwrap();
    let o = tamp()
        .arg("render")
        .arg(&magic)
        .arg("--out")
        .arg(&fig)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    // Bad output extension and record world out of range.
    let o = tamp()
        .arg("render")
        .arg(&junk)
        .arg("--out")
        .arg(temp("x.jpg"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = tamp()
        .args([
            "sim",
            "--scenario",
            "stopped-car",
            "--worlds",
            "2",
            "--record-world",
            "2",
            "--record",
        ])
        .arg(temp("never.mcap"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    // Curves: bad CSV header is bad input; a good one draws.
    let dir = temp("run");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("bad.csv"), "x,y\n1,2\n").unwrap();
    let o = tamp()
        .args(["plot", "curves"])
        .arg(&dir)
        .arg("--out")
        .arg(temp("c.png"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    std::fs::remove_file(dir.join("bad.csv")).unwrap();
    let rows = tamp_learners::CurveRow {
        step: 0,
        updates: 0,
        episodes: 0,
        recent_return: f64::NAN,
        loss: 0.0,
        actor_loss: 0.0,
    };
    let curve: Vec<_> = (0..50u64)
        .map(|i| tamp_learners::CurveRow {
            step: i * 100,
            recent_return: -100.0 + i as f64,
            loss: 1.0 / (1.0 + i as f32),
            ..rows.clone()
        })
        .collect();
    tamp_learners::write_curve_csv(&curve, &dir.join("ddpg.csv")).unwrap();
    let plots = |run: &Path, fig: &str| {
        let o = tamp()
            .args(["plot", "curves"])
            .arg(run)
            .arg("--out")
            .arg(temp(fig))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    plots(&dir, "c.svg");
    // A training run's directory: its curves are in curves/.
    let run = temp("run-dir");
    std::fs::create_dir_all(run.join("curves")).unwrap();
    std::fs::copy(dir.join("ddpg.csv"), run.join("curves/ddpg.csv")).unwrap();
    plots(&run, "run.svg");
}

#[test]
fn python_official_readers_accept_the_recording() {
    let path = temp("python.mcap");
    record_library(&path);
    let Some(text) = common::python_record_check(&path) else {
        return;
    };
    assert!(text.contains("OK"), "{text}");
    assert!(
        text.contains("foxglove.FrameTransforms") && text.contains("foxglove.SceneUpdate"),
        "{text}"
    );
    println!("{text}");
}
