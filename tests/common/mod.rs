//! Helpers shared by the integration tests that drive the `tamp` binary.
// Each test crate includes this module and uses a part of it.
#![allow(dead_code)]

pub mod eval;
pub mod record;

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub fn tamp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tamp"))
}

/// Starts `tamp ARGS` (stdout discarded, stderr piped) and returns it once `ready` holds; None
/// where it ended first or 120 s passed (then it is killed).
pub fn start_when(args: &[&str], ready: &dyn Fn() -> bool) -> Option<Child> {
    let mut child = tamp()
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn tamp");
    let start = Instant::now();
    loop {
        if child.try_wait().expect("wait").is_some() {
            return None;
        }
        if ready() {
            return Some(child);
        }
        if start.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `tests/record_check.py` on a recording (Python's official `mcap` reader, the schemas):
/// its output where it ran and accepted the file; None where python3 or its packages are
/// missing (a skip, printed). A rejected file fails the test.
pub fn python_record_check(path: &std::path::Path) -> Option<String> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = match Command::new("python3")
        .arg(root.join("tests/record_check.py"))
        .arg(path)
        .arg(root.join("record/src/SceneUpdate.json"))
        .arg(root.join("record/src/FrameTransforms.json"))
        .output()
    {
        Ok(o) => o,
        Err(e) => {
            println!("SKIP python check: python3 not runnable ({e})");
            return None;
        }
    };
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    if out.status.code() == Some(77) {
        println!("SKIP python check: {text}");
        return None;
    }
    assert!(
        out.status.success(),
        "Python's mcap reader rejects {}: {text}",
        path.display()
    );
    Some(text)
}
