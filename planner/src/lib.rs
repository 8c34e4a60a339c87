//! tamp: the planner library (MCTS over options), the option library, episodes with
//! replanning, evaluation, training and recording. The `tamp` command line (`main.rs`,
//! `cli/`) is a thin layer over it.
//!
//! See `ARCHITECTURE.md` at the repository root for the map.

// Search and option code indexes several per-lane and per-option arrays by the same index;
// index loops say that more plainly than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod cancel;
pub mod choice;
pub mod config;
pub mod episode;
pub mod eval;
pub mod mcts;
pub mod options;
pub mod progress;
/// Recordings and pictures: the `tamp-record` crate.
pub use tamp_record as record;
pub mod setup;
pub mod train;
