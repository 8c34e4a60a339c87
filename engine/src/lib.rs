//! tamp-engine: the batched road world and the vectorised LTL monitors.
//!
//! - `world`: `WorldBatch`, W worlds x `SLOTS` vehicles stepped together (struct of arrays),
//!   with snapshots for the planner and auto-reset for learners;
//! - `scenario`: world generators (the paper's test and training environments);
//! - `ltl`: LTL parser, compiler to three-valued monitors, HOA export;
//! - `predicates`, `features`, `layout`, `config`: the vocabulary and constants they share.
//!
//! See `ARCHITECTURE.md` at the repository root for the map.

// Struct-of-arrays code indexes several arrays by the same slot and lane; index loops say
// that more plainly than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod config;
pub mod dynamics;
pub mod features;
pub mod layout;
pub mod ltl;
pub mod math;
pub mod predicates;
pub mod rng;
pub mod scenario;
pub mod world;

/// Vehicle slots per world: the ego (slot 0) and up to 7 others.
pub const SLOTS: usize = 8;
/// Worlds per chunk: one SIMD lane each (8 f32 = one AVX register).
pub const LANES: usize = 8;

pub use config::{EngineConfig, ScenarioConfig, ScenarioSet};
pub use features::FEATURES;
pub use predicates::Predicate;
pub use scenario::{Generator, Kind, TrafficScenario, VehicleSpec, WorldSpec};
pub use world::{AutoReset, Reason, WorldBatch, WorldSnapshot, WorldStatus};
