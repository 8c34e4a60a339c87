//! How long work (training, evaluation) reports its progress without knowing who watches:
//! the command line draws bars (`cli/progress.rs`), tests and library callers pass `Silent`.

/// A source of progress tasks; one per run.
pub trait Progress: Send + Sync {
    /// A task of `total` units (steps, worlds), shown as `label`.
    fn task(&self, label: &str, total: u64) -> Box<dyn Task>;
}

/// One task's progress.
pub trait Task: Send + Sync {
    fn set_position(&self, done: u64);
    fn inc(&self, n: u64);
    /// A short status (e.g. the recent return).
    fn set_message(&self, message: String);
    fn finish(&self);
}

/// Reports nothing.
pub struct Silent;

impl Progress for Silent {
    fn task(&self, _label: &str, _total: u64) -> Box<dyn Task> {
        Box::new(Silent)
    }
}

impl Task for Silent {
    fn set_position(&self, _done: u64) {}
    fn inc(&self, _n: u64) {}
    fn set_message(&self, _message: String) {}
    fn finish(&self) {}
}
