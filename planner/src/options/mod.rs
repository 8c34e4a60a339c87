//! Options: temporally extended behaviours the planner chooses between (SPEC section 6).
//!
//! The contract (`DrivingOption`): a low-level policy (`act`), an LTL formula phi_o that must
//! hold while it runs (`formula`), an initiation condition (`can_start`) and a termination
//! condition (`goal`, besides the fixed duration, a violation or the end of the episode,
//! which the runner handles; `has_goal` says whether it can hold at all, so that drivers call
//! it through `reached_goal` and skip the observation for options that have none). Options
//! see the ego through `EgoObs`: the feature vector the learned policies were trained on, and
//! the ego's physical state for hand-coded ones.

mod default;
mod finish;
mod follow;
mod lane_change;
pub mod learned;
mod pass;
pub mod simple;
mod stop;
pub mod training;
mod wait;

use std::sync::Arc;

use tamp_engine::WorldBatch;
use tamp_engine::world::{Params, RuleError, VehicleView};

/// Most options in a set (the tree's edge arrays are sized by it).
pub const MAX_OPTIONS: usize = 8;

/// What an option sees of world `w` at a tick.
#[derive(Clone, Copy, Debug)]
pub struct EgoObs<'a> {
    /// The ego's feature vector, `FEATURES` long (see `tamp_engine::features`); empty while
    /// a batch with lazy features has them out of date (`DrivingOption::reads_features`).
    pub features: &'a [f32],
    pub ego: VehicleView,
    pub params: &'a Params,
    /// Ticks since this option started.
    pub option_ticks: u32,
    /// The lane the ego was in when this option started.
    pub start_lane: u8,
}

impl<'a> EgoObs<'a> {
    /// The observation of world `w` of `batch`.
    pub fn of(batch: &'a WorldBatch, w: usize) -> EgoObs<'a> {
        EgoObs {
            features: batch.world_features(w).unwrap_or(&[]),
            ego: batch
                .vehicle(w, 0)
                .expect("the ego is always alive in a live world"),
            params: batch.params(),
            option_ticks: batch.option_ticks(w),
            start_lane: batch.reference_lane(w),
        }
    }
}

/// One option: see the module docs for the contract.
pub trait DrivingOption: Send + Sync {
    /// Display name, e.g. "Default".
    fn name(&self) -> &str;
    /// One letter for trees and pictures (the paper's Figure 3).
    fn letter(&self) -> char;
    /// The LTL formula phi_o (Spot syntax over the world's predicates), if any.
    fn formula(&self) -> Option<&str> {
        None
    }
    /// Initiation condition.
    fn can_start(&self, _obs: &EgoObs) -> bool {
        true
    }
    /// The control `[a, psi_dot]` for this tick.
    fn act(&self, obs: &EgoObs) -> [f32; 2];
    /// Successful termination before the fixed duration.
    fn goal(&self, _obs: &EgoObs) -> bool {
        false
    }
    /// Whether `goal` can ever hold. An option that keeps the default `goal` (it always runs
    /// its whole duration) may say `false`, so that drivers skip building the observation a
    /// `goal` call reads at every tick; `true` is always correct.
    fn has_goal(&self) -> bool {
        true
    }
    /// Whether `can_start`, `act` or `goal` read `EgoObs::features`. A set none of whose
    /// options does (the Simple set: they read the vehicles) lets the search skip the
    /// features in its world steps (`WorldBatch::set_lazy_features`), where `features` is
    /// then empty; `true` is always correct.
    fn reads_features(&self) -> bool {
        true
    }
}

/// `option.goal(obs)`, the observation built only where the option has a goal.
#[inline]
pub fn reached_goal(option: &dyn DrivingOption, batch: &WorldBatch, w: usize) -> bool {
    option.has_goal() && option.goal(&EgoObs::of(batch, w))
}

/// An ordered set of options, with the one the "Manual" prior prefers.
#[derive(Clone)]
pub struct OptionSet {
    pub name: String,
    pub options: Vec<Arc<dyn DrivingOption>>,
    /// Index of the default "stay in lane" option.
    pub default: usize,
}

impl OptionSet {
    pub fn len(&self) -> usize {
        self.options.len()
    }

    pub fn is_empty(&self) -> bool {
        self.options.is_empty()
    }

    /// Registers every option's formula in `batch`; returns the formula id per option.
    pub fn register(&self, batch: &mut WorldBatch) -> Result<Vec<Option<u8>>, RuleError> {
        self.options
            .iter()
            .map(|o| o.formula().map(|f| batch.add_option_formula(f)).transpose())
            .collect()
    }

    pub fn letters(&self) -> String {
        self.options.iter().map(|o| o.letter()).collect()
    }

    /// Looks an option up by name (case-insensitive).
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.options
            .iter()
            .position(|o| o.name().eq_ignore_ascii_case(name))
    }
}
