//! Recordings cut short: a killed `tamp sim --record` leaves a file readable up to its last
//! chunk; SIGINT and SIGTERM finish the recording (sim and plan); `flush` reaches the file and
//! dropping the recorder finishes it.

mod common;

use common::record::{batch, check_indexes, temp};

use std::path::Path;
use std::process::Command;

use tamp::record::{self, Recorder, Recording, WriterMode};

/// A long recorded run (world 0 of no-stopped-car seed 2 drives 25 s) in a large batch, so it
/// is still running when the test stops it. Returns the child once the file holds `bytes`.
fn start_long_recording(path: &Path, bytes: u64) -> Option<std::process::Child> {
    let sim = [
        "sim",
        "--scenario",
        "no-stopped-car",
        "--seed",
        "2",
        "--worlds",
        "30000",
        "--quiet",
    ];
    start_recording(&sim, path, bytes)
}

/// `tamp ARGS --record PATH`, returned once PATH holds `bytes` bytes (None: the run ended
/// first, or nothing came within 120 s).
fn start_recording(args: &[&str], path: &Path, bytes: u64) -> Option<std::process::Child> {
    let _ = std::fs::remove_file(path);
    let p = path.to_str().expect("a UTF-8 path").to_string();
    let mut all: Vec<&str> = args.to_vec();
    all.extend(["--record", &p]);
    common::start_when(&all, &|| {
        std::fs::metadata(path).map(|m| m.len()).unwrap_or(0) >= bytes
    })
}

/// Sends SIGINT and waits: the exit status, or None where no `kill` command exists.
fn interrupt(child: std::process::Child) -> Option<std::process::ExitStatus> {
    signal(child, "INT")
}

/// Sends SIG`name` (INT, TERM) and waits: the exit status, or None where no `kill` command
/// exists.
fn signal(mut child: std::process::Child, name: &str) -> Option<std::process::ExitStatus> {
    let st = Command::new("kill")
        .args([&format!("-{name}"), &child.id().to_string()])
        .status();
    if !st.is_ok_and(|s| s.success()) {
        let _ = child.kill();
        println!("SKIP: no `kill` command to send SIG{name}");
        return None;
    }
    Some(child.wait().expect("wait"))
}

/// A recording stopped mid-episode and finished: summary, indexes, every message readable.
fn assert_finished_mid_episode(path: &Path) {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("finished file has a summary");
    check_indexes(&bytes, &summary);
    let n: u64 = summary.stats.as_ref().unwrap().message_count;
    let mut read = 0u64;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        m.expect("message");
        read += 1;
    }
    assert_eq!(n, read);
    let rec = Recording::open(path).unwrap();
    assert!(rec.truncated.is_none());
    assert!(
        !rec.ego.last().unwrap()["done"].as_bool().unwrap(),
        "stopped mid-episode"
    );
}

#[test]
fn killed_recording_is_readable_up_to_the_last_chunk() {
    let path = temp("killed.mcap");
    // Past the schemas (about 38 KB, uncompressed before the first chunk) and the opening
    // chunk: at least one chunk of ticks is in the file.
    let Some(mut child) = start_long_recording(&path, 50_000) else {
        println!("SKIP: the run finished before it could be killed");
        return;
    };
    child.kill().expect("kill");
    child.wait().expect("wait");
    let rec = Recording::open(&path).expect("a killed recording still opens");
    assert!(
        rec.frames.len() >= record::FLUSH_TICKS as usize,
        "{} frames",
        rec.frames.len()
    );
    for (t, fr) in rec.frames.iter().enumerate() {
        assert_eq!(fr.time_ns, t as u64 * 100_000_000);
        assert!(fr.vehicles.iter().any(|v| v.kind == "ego"));
    }
    // It was cut short: no footer, no summary.
    let bytes = std::fs::read(&path).unwrap();
    assert!(rec.truncated.is_some() || mcap::Summary::read(&bytes).ok().flatten().is_none());
}

#[test]
fn ctrl_c_finishes_the_recording() {
    let path = temp("interrupted.mcap");
    let Some(child) = start_long_recording(&path, 50_000) else {
        println!("SKIP: the run finished before it could be interrupted");
        return;
    };
    let Some(status) = interrupt(child) else { return };
    assert_eq!(status.code(), Some(130), "interrupted runs exit with 130");
    assert_finished_mid_episode(&path);
}

/// The writer behind the recorder (a thread, or the calling thread): `flush` returns once the
/// closed chunk is in the file (readable while the recording goes on), and dropping an
/// unfinished recorder (as a panic does) still writes the summary.
#[test]
fn flush_reaches_the_file_and_drop_finishes_it() {
    for mode in [WriterMode::Thread, WriterMode::Inline] {
        let path = temp(&format!("flush-{mode:?}.mcap"));
        let mut b = batch("no-stopped-car", 2, 1);
        let mut rec = Recorder::create_with(&path, &b, mode).expect("create");
        rec.record_tick(&b, 0, None, None).expect("tick");
        for _ in 0..7 {
            b.step(None);
            rec.record_tick(&b, 0, None, None).expect("tick");
        }
        rec.flush().expect("flush");
        let cut = Recording::open(&path).expect("a flushed recording opens");
        assert_eq!(cut.frames.len(), 8, "every tick before the flush is in the file");
        assert!(
            cut.truncated.is_some()
                || mcap::Summary::read(&std::fs::read(&path).unwrap())
                    .ok()
                    .flatten()
                    .is_none()
        );
        for _ in 0..30 {
            b.step(None);
            rec.record_tick(&b, 0, None, None).expect("tick");
        }
        drop(rec);
        let bytes = std::fs::read(&path).unwrap();
        let summary = mcap::Summary::read(&bytes)
            .expect("summary")
            .expect("a dropped recorder finishes the file");
        check_indexes(&bytes, &summary);
        let n = summary.stats.as_ref().unwrap().message_count;
        assert_eq!(n, mcap::MessageStream::new(&bytes).unwrap().count() as u64);
        let rec = Recording::open(&path).expect("open");
        assert!(rec.truncated.is_none());
        assert_eq!(rec.frames.len(), 38);
        for (t, fr) in rec.frames.iter().enumerate() {
            assert_eq!(fr.time_ns, t as u64 * 100_000_000);
        }
    }
}

/// SIGINT or SIGTERM during `tamp plan --record`: the episode stops between ticks, the file is
/// finished (summary, indexes, every message readable, Python's `mcap` reader accepts it) and
/// the exit code is 130 / 143.
#[test]
fn signals_finish_a_planned_recording() {
    for (name, code) in [("INT", 130), ("TERM", 143)] {
        let path = temp(&format!("plan-interrupted-{name}.mcap"));
        // Slow searches (2,000 iterations each), so the episode runs long enough to interrupt.
        let plan = [
            "plan",
            "--scenario",
            "stopped-car",
            "--world",
            "1",
            "--iterations",
            "2000",
        ];
        let Some(child) = start_recording(&plan, &path, 50_000) else {
            println!("SKIP: the episode ended before it could be interrupted");
            continue;
        };
        let Some(status) = signal(child, name) else { return };
        if status.code() == Some(0) {
            println!("SKIP: the episode ended as the signal came");
            continue;
        }
        assert_eq!(status.code(), Some(code), "SIG{name}");
        assert_finished_mid_episode(&path);
        common::python_record_check(&path);
    }
}
