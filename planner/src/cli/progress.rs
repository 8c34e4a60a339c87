//! Progress bars (indicatif) behind the library's `Progress` hook.

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use tamp::progress::{Progress, Task};

/// Bars in one style, stacked under one `MultiProgress` where several run at once.
pub struct Bars {
    multi: Option<MultiProgress>,
    template: &'static str,
}

impl Bars {
    /// Training steps: `name [====>   ] step/total elapsed eta message`.
    pub fn steps(multi: Option<MultiProgress>) -> Bars {
        Bars {
            multi,
            template: "{prefix:>16} [{bar:30}] {pos:>8}/{len:8} {elapsed:>4} eta {eta:>4} {msg}",
        }
    }

    /// Evaluation worlds of one table row.
    pub fn worlds() -> Bars {
        Bars {
            multi: None,
            template: "{prefix} [{bar:30}] {pos}/{len} worlds {elapsed_precise} (eta {eta})",
        }
    }
}

struct Bar(ProgressBar);

impl Progress for Bars {
    fn task(&self, label: &str, total: u64) -> Box<dyn Task> {
        let bar = ProgressBar::new(total);
        let bar = match &self.multi {
            Some(m) => m.add(bar),
            None => bar,
        };
        bar.set_style(
            ProgressStyle::with_template(self.template)
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_prefix(label.to_string());
        Box::new(Bar(bar))
    }
}

impl Task for Bar {
    fn set_position(&self, done: u64) {
        self.0.set_position(done);
    }
    fn inc(&self, n: u64) {
        self.0.inc(n);
    }
    fn set_message(&self, message: String) {
        self.0.set_message(message);
    }
    fn finish(&self) {
        self.0.finish();
    }
}
