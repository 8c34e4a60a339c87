//! `tamp train all`'s jobs and the scheduler that runs them `jobs` at a time.
//!
//! The order: the largest end-to-end net first (the longest job: 256 hidden units cost ~5x
//! the others per step), then the options, the remaining end-to-end nets, and last the high
//! levels. A high level over learned options waits (on a condition variable) until every
//! option of its control has finished; a worker that took it earlier sat idle while a queued
//! end-to-end net could have run (seen in the paper-budget run). Every job is a deterministic
//! function of its inputs, so the order changes wall time only, never a result.

use std::collections::VecDeque;
use std::path::Path;
use std::sync::{Condvar, Mutex};
use std::time::Duration;

use tamp_engine::config::EngineConfig;

use super::{
    JobRun, JobSummary, TrainConfig, end_to_end_stem, high_level_stem, set_control, train_end_to_end_job,
    train_high_level_job, train_option_job,
};
use crate::options::training::Control;

/// One training job of `tamp train all`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Job {
    /// An option (by name) under a control.
    Option(String, Control),
    /// The high level over an option set (`HIGH_LEVEL_SETS`).
    HighLevel(String),
    /// An end-to-end baseline of this hidden width.
    EndToEnd(usize),
}

impl Job {
    /// The job's policy file stem (also its checkpoint's and record's name).
    pub fn stem(&self) -> String {
        match self {
            Job::Option(name, control) => control.stem(name),
            Job::HighLevel(set) => high_level_stem(set).to_string(),
            Job::EndToEnd(h) => end_to_end_stem(*h),
        }
    }

    /// The control whose options this job needs finished first (a high level over trained
    /// options).
    fn waits_for(&self) -> Option<Control> {
        match self {
            Job::HighLevel(set) => set_control(set).filter(|c| *c != Control::BaseLaw),
            _ => None,
        }
    }
}

/// Every job of `tc`, in the order they start.
pub fn jobs(tc: &TrainConfig) -> Vec<Job> {
    let mut e2e = tc.end_to_end_hidden.clone();
    e2e.sort_unstable_by(|a, b| b.cmp(a));
    let mut out = Vec::new();
    out.extend(e2e.first().map(|&h| Job::EndToEnd(h)));
    for &control in &tc.option_controls {
        out.extend(tc.options.iter().map(|o| Job::Option(o.clone(), control)));
    }
    out.extend(e2e.iter().skip(1).map(|&h| Job::EndToEnd(h)));
    out.extend(tc.high_level_sets.iter().map(|s| Job::HighLevel(s.clone())));
    out
}

/// What the workers share: the queue, and per control how many of its options finished and
/// how many failed (a condition variable wakes the high levels that wait for them).
struct Board {
    queue: VecDeque<usize>,
    finished: Vec<(Control, usize, usize)>,
}

impl Board {
    fn counts(&mut self, c: Control) -> &mut (Control, usize, usize) {
        if let Some(i) = self.finished.iter().position(|e| e.0 == c) {
            &mut self.finished[i]
        } else {
            self.finished.push((c, 0, 0));
            self.finished.last_mut().expect("just pushed")
        }
    }
}

/// Runs `list` on `workers` threads; the results come back in `list`'s order. With the run's
/// stop request set, no job starts any more (the running ones stop at their next step).
pub fn run_jobs(
    engine: &EngineConfig,
    tc: &TrainConfig,
    out: &Path,
    run: &JobRun,
    list: &[Job],
    workers: usize,
) -> Vec<anyhow::Result<JobSummary>> {
    let per_control = |c: Control| {
        list.iter()
            .filter(|j| matches!(j, Job::Option(_, x) if *x == c))
            .count()
    };
    let board = Mutex::new(Board {
        queue: (0..list.len()).collect(),
        finished: Vec::new(),
    });
    let changed = Condvar::new();
    let results: Mutex<Vec<Option<anyhow::Result<JobSummary>>>> =
        Mutex::new((0..list.len()).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..workers.max(1) {
            s.spawn(|| {
                loop {
                    if run.cancel.is_cancelled() {
                        break;
                    }
                    let Some(i) = board.lock().expect("board").queue.pop_front() else {
                        break;
                    };
                    let job = &list[i];
                    let r = match job {
                        Job::Option(name, control) => {
                            let r = train_option_job(engine, tc, name, *control, out, run);
                            let mut b = board.lock().expect("board");
                            let e = b.counts(*control);
                            e.1 += 1;
                            e.2 += r.is_err() as usize;
                            changed.notify_all();
                            r
                        }
                        Job::HighLevel(set) => {
                            let failed = match job.waits_for() {
                                Some(c) => {
                                    let need = per_control(c);
                                    let mut b = board.lock().expect("board");
                                    // Timed, so a stop request is seen while waiting.
                                    while b.counts(c).1 < need && !run.cancel.is_cancelled() {
                                        b = changed
                                            .wait_timeout(b, Duration::from_millis(100))
                                            .expect("board")
                                            .0;
                                    }
                                    b.counts(c).2 > 0
                                }
                                None => false,
                            };
                            if run.cancel.is_cancelled() {
                                Err(crate::setup::Interrupted(format!("{set} high level not started")).into())
                            } else if failed {
                                Err(anyhow::anyhow!(
                                    "high level over the {set} options: an option failed to train"
                                ))
                            } else {
                                train_high_level_job(engine, tc, set, out, out, run)
                            }
                        }
                        Job::EndToEnd(h) => train_end_to_end_job(engine, tc, *h, out, run),
                    };
                    results.lock().expect("results")[i] = Some(r);
                }
            });
        }
    });
    results
        .into_inner()
        .expect("results")
        .into_iter()
        .enumerate()
        .map(|(i, r)| {
            r.unwrap_or_else(|| {
                Err(crate::setup::Interrupted(format!("{} not started", list[i].stem())).into())
            })
        })
        .collect()
}
