//! The binary under SIGINT, SIGTERM and SIGKILL: `tamp eval` and `tamp train option` stop,
//! finish what they write and exit with 128 + the signal's number; a killed training run
//! resumes to the bytes of an uninterrupted one. (`tamp plan --record` and `tamp sim --record`
//! under the same signals: `tests/record.rs`, with the recording's own checks.)
#![cfg(unix)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};

use common::{start_when, tamp};
use std::time::{Duration, Instant};

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tamp-signals-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Sends `signal` and waits for the exit, within 30 s (a stop must be prompt).
fn signal_and_wait(mut child: Child, signal: i32) -> (ExitStatus, String) {
    // SAFETY: kill(2) on our own child's pid; no memory is shared.
    let r = unsafe { libc::kill(child.id() as libc::pid_t, signal) };
    assert_eq!(r, 0, "kill failed");
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no exit within 30 s of signal {signal}"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        use std::io::Read;
        let _ = e.read_to_string(&mut err);
    }
    (status, err)
}

#[test]
fn eval_stops_on_sigint_and_sigterm_with_partial_results() {
    for (signal, code) in [(libc::SIGINT, 130), (libc::SIGTERM, 143)] {
        let out = temp(&format!("eval-{signal}"));
        let o = out.to_str().unwrap().to_string();
        let args = ["eval", "--out", &o, "--quiet", "--threads", "2"];
        // Wait until it has evaluated for a while (the Table 1 run takes about 90 s here).
        let begun = Instant::now();
        let Some(child) = start_when(&args, &|| begun.elapsed() > Duration::from_secs(3)) else {
            panic!("tamp eval ended within 3 s");
        };
        let (status, err) = signal_and_wait(child, signal);
        assert_eq!(status.code(), Some(code), "signal {signal}: {err}");
        let table = std::fs::read_to_string(out.join("table1.md")).expect("the partial table");
        assert!(table.starts_with("PARTIAL:"), "{table}");
        let run: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("worlds.json")).unwrap()).unwrap();
        assert_eq!(run["header"]["partial"], true);
        let n = run["outcomes"].as_array().unwrap().len();
        assert!(n > 0 && n < 2 * 11 * 100, "{n} outcomes");
        // Nothing is overwritten by the next run without --force.
        let again = tamp().args(["eval", "--out", &o, "--quiet"]).output().unwrap();
        assert_eq!(again.status.code(), Some(2));
    }
}

/// A small option training config: 120,000 steps (about 6 s), a checkpoint every 10,000.
fn small_train_config(dir: &Path) -> PathBuf {
    let path = dir.join("small.toml");
    std::fs::write(
        &path,
        "eval_worlds = 16\n[option_ddpg]\ntotal_steps = 120_000\ncheckpoint_every = 10_000\nlog_every = 5_000\n",
    )
    .unwrap();
    path
}

fn train_left(config: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut c = tamp();
    c.args(["train", "option", "Left", "--seed", "3", "--config"])
        .arg(config)
        .arg("--out")
        .arg(out)
        .args(extra);
    c
}

#[test]
fn train_option_stops_with_a_checkpoint_and_a_killed_run_resumes_to_the_same_bytes() {
    let dir = temp("train");
    let config = small_train_config(&dir);
    let whole = dir.join("whole");
    let st = train_left(&config, &whole, &[])
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success());
    let policy = std::fs::read(whole.join("left.safetensors")).unwrap();
    let curve = std::fs::read(whole.join("curves/left.csv")).unwrap();

    // SIGINT and SIGTERM: a checkpoint, no policy, 130 / 143; --resume finishes it.
    for (signal, code) in [(libc::SIGINT, 130), (libc::SIGTERM, 143)] {
        let out = dir.join(format!("cut-{signal}"));
        let state = out.join("checkpoints/left/state.json");
        let mut cmd = train_left(&config, &out, &[]);
        let args: Vec<String> = cmd.get_args().map(|a| a.to_string_lossy().into_owned()).collect();
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let Some(child) = start_when(&args, &|| state.is_file()) else {
            panic!("the run ended before its first checkpoint");
        };
        let (status, err) = signal_and_wait(child, signal);
        assert_eq!(status.code(), Some(code), "signal {signal}: {err}");
        assert!(err.contains("--resume"), "{err}");
        assert!(state.is_file());
        assert!(!out.join("left.safetensors").exists());
        // Without --resume (or --force) the checkpoint is not overwritten.
        let refused = cmd.stderr(Stdio::piped()).output().unwrap();
        assert_eq!(
            refused.status.code(),
            Some(2),
            "{}",
            String::from_utf8_lossy(&refused.stderr)
        );
        let resumed = train_left(&config, &out, &["--resume"])
            .stderr(Stdio::null())
            .status()
            .unwrap();
        assert!(resumed.success());
        assert_eq!(
            std::fs::read(out.join("left.safetensors")).unwrap(),
            policy,
            "signal {signal}"
        );
        assert_eq!(std::fs::read(out.join("curves/left.csv")).unwrap(), curve);
        assert!(!out.join("checkpoints/left").exists());
    }

    // SIGKILL after a periodic checkpoint: --resume continues from it to the same bytes, and
    // `tamp export --checkpoint` reads the checkpoint the killed run left.
    let out = dir.join("killed");
    let state = out.join("checkpoints/left/state.json");
    let cmd = train_left(&config, &out, &[]);
    let args: Vec<String> = cmd.get_args().map(|a| a.to_string_lossy().into_owned()).collect();
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let Some(child) = start_when(&args, &|| state.is_file()) else {
        panic!("the run ended before its first checkpoint");
    };
    let (status, _) = signal_and_wait(child, libc::SIGKILL);
    assert_eq!(status.code(), None, "killed");
    let exported = dir.join("exported.safetensors");
    let ex = tamp()
        .args(["export", "--checkpoint"])
        .arg(out.join("checkpoints/left"))
        .arg("--out")
        .arg(&exported)
        .output()
        .unwrap();
    assert!(ex.status.success(), "{}", String::from_utf8_lossy(&ex.stderr));
    assert!(exported.is_file());
    let resumed = train_left(&config, &out, &["--resume"])
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(resumed.success());
    assert_eq!(std::fs::read(out.join("left.safetensors")).unwrap(), policy);
    assert_eq!(std::fs::read(out.join("curves/left.csv")).unwrap(), curve);
}
