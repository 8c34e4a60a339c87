//! The LTL monitors inside the world step: flat transition tables over the world's
//! predicate masks, one `u8` state per world and formula.
//!
//! A `MonitorTable` is built from a compiled `ltl::Monitor` by enumerating its transition
//! function once; the hot loop is then a projection of the ego's mask onto the formula's
//! propositions and one table look-up.

use crate::ltl::{LtlError, Monitor, Verdict};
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

/// One formula as a dense table: `next[state * letters + letter]`.
#[derive(Clone, Debug)]
pub struct MonitorTable {
    source: String,
    /// World predicate bit for each of the formula's propositions (letter bit i).
    prop_bits: Vec<u32>,
    letters: usize,
    next: Vec<u8>,
    verdict: Vec<Verdict>,
    initial: u8,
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

    /// Tabulates a compiled monitor over the world's predicate bits.
    pub fn from_monitor(m: &Monitor, source: &str) -> Result<MonitorTable, RuleError> {
        let mut prop_bits = Vec::new();
        for name in m.propositions() {
            match Predicate::from_name(name) {
                Some(p) => prop_bits.push(p as u32),
                None => {
                    let known: Vec<&str> = Predicate::ALL.iter().map(|p| p.name()).collect();
                    return Err(RuleError::UnknownProposition {
                        formula: source.to_string(),
                        name: name.to_string(),
                        known: known.join(", "),
                    });
                }
            }
        }
        let letters = 1usize << prop_bits.len();
        let states = m.num_states();
        if states > 255 {
            return Err(RuleError::TooManyStates {
                formula: source.to_string(),
                states,
            });
        }
        let mut next = Vec::with_capacity(states * letters);
        for s in 0..states {
            for letter in 0..letters {
                next.push(m.step(s as u8, letter as u32));
            }
        }
        let verdict = (0..states).map(|s| m.verdict(s as u8)).collect();
        Ok(MonitorTable {
            source: source.to_string(),
            prop_bits,
            letters,
            next,
            verdict,
            initial: m.initial(),
        })
    }

    pub fn source(&self) -> &str {
        &self.source
    }

    pub fn initial(&self) -> u8 {
        self.initial
    }

    pub fn verdict(&self, state: u8) -> Verdict {
        self.verdict[state as usize]
    }

    /// The formula's letter for a world predicate mask.
    #[inline(always)]
    pub fn letter(&self, mask: u32) -> usize {
        let mut letter = 0usize;
        for (i, &bit) in self.prop_bits.iter().enumerate() {
            letter |= (((mask >> bit) & 1) as usize) << i;
        }
        letter
    }

    #[inline(always)]
    pub fn step(&self, state: u8, mask: u32) -> u8 {
        self.next[state as usize * self.letters + self.letter(mask)]
    }

    #[inline(always)]
    pub fn is_reject(&self, state: u8) -> bool {
        self.verdict[state as usize] == Verdict::Reject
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
