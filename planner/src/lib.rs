//! tamp: the planner library (MCTS over options), the option library, episodes with
//! replanning, and the `tamp` command line.
//!
//! See `ARCHITECTURE.md` at the repository root for the map.

pub mod cli;
pub mod config;
pub mod episode;
pub mod eval;
pub mod mcts;
pub mod options;
pub mod record;
pub mod train;
