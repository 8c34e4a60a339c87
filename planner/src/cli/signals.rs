//! Ctrl-C and SIGTERM for the command line: the first sets the process's `Cancel` flag (long
//! loops check it and finish their files), a second ends the process with 130.

use std::sync::OnceLock;

use tamp::cancel::Cancel;

static CANCEL: OnceLock<Cancel> = OnceLock::new();

/// The process's cancellation flag, with the signal handler installed (once).
pub fn cancel_on_signal() -> Cancel {
    CANCEL
        .get_or_init(|| {
            let flag = Cancel::new();
            let handler = flag.clone();
            // Without a handler (another one is installed) the signals keep their default.
            let _ = ctrlc::set_handler(move || {
                if handler.cancel() {
                    std::process::exit(130);
                }
            });
            flag
        })
        .clone()
}
