//! tamp-engine: the batched road world and the vectorised LTL monitors.
//!
//! See `ARCHITECTURE.md` at the repository root for the map of modules.

pub mod ltl;
pub mod predicates;
