//! The LTL monitors inside the world step: flat transition tables over the world's
//! predicate masks, one `u8` state per world and formula.
//!
//! A `MonitorTable` wraps the LTL module's `BoundMonitor`, whose table is indexed directly by
//! the low bits of the ego's predicate mask, so the hot loop is one table look-up.

use crate::ltl::{BoundMonitor, LtlError, Monitor, Verdict};
use crate::predicates::Predicate;

/// Most monitors a world runs at once: the global rules plus one option formula.
pub const MAX_MONITORS: usize = 6;
/// Most global rules.
pub const MAX_GLOBAL_RULES: usize = MAX_MONITORS - 1;
/// Marker for "no option formula".
pub const NO_FORMULA: u8 = u8::MAX;

/// A rule that cannot be monitored in the world.
#[derive(Debug, thiserror::Error)]
pub enum RuleError {
    #[error("rule `{formula}`: {source}")]
    Ltl {
        formula: String,
        #[source]
        source: LtlError,
    },
    #[error("rule `{formula}`: unknown proposition `{name}` (the world labels: {known})")]
    UnknownProposition {
        formula: String,
        name: String,
        known: String,
    },
    #[error("rule `{formula}`: {states} automaton states, at most 255 fit a world's u8 state")]
    TooManyStates { formula: String, states: usize },
    #[error("{count} rules, at most {max} can run at once")]
    TooMany { count: usize, max: usize },
}

/// One formula's monitor over the world's predicate masks: the LTL module's `BoundMonitor`
/// (one shift, one AND and one table load per step), with the names the world step uses.
#[derive(Clone, Debug)]
pub struct MonitorTable {
    bound: BoundMonitor,
}

impl MonitorTable {
    /// Compiles `formula` and binds its propositions to the world's predicates.
    pub fn compile(formula: &str) -> Result<MonitorTable, RuleError> {
        let m = Monitor::compile(formula).map_err(|source| RuleError::Ltl {
            formula: formula.to_string(),
            source,
        })?;
        Self::from_monitor(&m, formula)
    }

    /// Binds a compiled monitor to the world's predicate bits.
    pub fn from_monitor(m: &Monitor, source: &str) -> Result<MonitorTable, RuleError> {
        for name in m.propositions() {
            if Predicate::from_name(name).is_none() {
                let known: Vec<&str> = Predicate::ALL.iter().map(|p| p.name()).collect();
                return Err(RuleError::UnknownProposition {
                    formula: source.to_string(),
                    name: name.to_string(),
                    known: known.join(", "),
                });
            }
        }
        if m.num_states() > 255 {
            return Err(RuleError::TooManyStates {
                formula: source.to_string(),
                states: m.num_states(),
            });
        }
        let bound = BoundMonitor::bind(m).map_err(|source_err| RuleError::Ltl {
            formula: source.to_string(),
            source: source_err,
        })?;
        Ok(MonitorTable { bound })
    }

    pub fn source(&self) -> &str {
        self.bound.source()
    }

    pub fn initial(&self) -> u8 {
        self.bound.initial()
    }

    pub fn num_states(&self) -> usize {
        self.bound.num_states()
    }

    pub fn verdict(&self, state: u8) -> Verdict {
        self.bound.verdict(state)
    }

    #[inline(always)]
    pub fn step(&self, state: u8, mask: u32) -> u8 {
        self.bound.step_mask(state, mask)
    }

    #[inline(always)]
    pub fn is_reject(&self, state: u8) -> bool {
        self.bound.is_reject(state)
    }
}

/// The monitors of a batch: global rules for every world, and a registry of option formulas
/// that a world can start (one at a time).
#[derive(Clone, Debug, Default)]
pub struct Rules {
    pub global: Vec<MonitorTable>,
    pub options: Vec<MonitorTable>,
}

impl Rules {
    /// Compiles the global rule set.
    pub fn new(global: &[String]) -> Result<Rules, RuleError> {
        if global.len() > MAX_GLOBAL_RULES {
            return Err(RuleError::TooMany {
                count: global.len(),
                max: MAX_GLOBAL_RULES,
            });
        }
        let global = global
            .iter()
            .map(|f| MonitorTable::compile(f))
            .collect::<Result<_, _>>()?;
        Ok(Rules {
            global,
            options: Vec::new(),
        })
    }

    /// Registers an option formula; returns its id for `WorldBatch::begin_option`.
    pub fn add_option_formula(&mut self, formula: &str) -> Result<u8, RuleError> {
        if self.options.len() >= NO_FORMULA as usize {
            return Err(RuleError::TooMany {
                count: self.options.len() + 1,
                max: NO_FORMULA as usize,
            });
        }
        self.options.push(MonitorTable::compile(formula)?);
        Ok((self.options.len() - 1) as u8)
    }
}
