//! tamp: the planner library (MCTS over options), the option library, episodes with
//! replanning, and the `tamp` command line.
//!
//! See `ARCHITECTURE.md` at the repository root for the map.

// Search and option code indexes several per-lane and per-option arrays by the same index;
// index loops say that more plainly than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod cli;
pub mod config;
pub mod episode;
pub mod eval;
pub mod mcts;
pub mod options;
pub mod record;
pub mod train;
