//! SIGINT, SIGTERM and SIGHUP for the command line: the first sets the process's `Cancel` flag
//! (long loops check it and finish their files) and decides the exit code, 128 + its number
//! (130, 143, 129); a second one ends the process at once with its own code.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicI32, Ordering};

use tamp::cancel::Cancel;

static CANCEL: OnceLock<Cancel> = OnceLock::new();
/// The first signal received (0: none).
static FIRST: AtomicI32 = AtomicI32::new(0);

/// The process's cancellation flag, with the signal handlers installed (once).
pub fn cancel_on_signal() -> Cancel {
    CANCEL
        .get_or_init(|| {
            let flag = Cancel::new();
            install(flag.clone());
            flag
        })
        .clone()
}

#[cfg(unix)]
fn install(flag: Cancel) {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    // Without the handlers (registration failed) the signals keep their default.
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) else {
        return;
    };
    std::thread::spawn(move || {
        for sig in signals.forever() {
            if FIRST
                .compare_exchange(0, sig, Ordering::SeqCst, Ordering::SeqCst)
                .is_err()
            {
                std::process::exit(128 + sig);
            }
            flag.cancel();
        }
    });
}

#[cfg(not(unix))]
fn install(_flag: Cancel) {}

/// The exit code of a run interrupted by a signal: 128 + the first signal's number (130 when
/// the interruption came from elsewhere).
pub fn interrupted_exit_code() -> u8 {
    match FIRST.load(Ordering::SeqCst) {
        s @ 1..=127 => 128 + s as u8,
        _ => 130,
    }
}
