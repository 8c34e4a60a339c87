//! Compiled monitors: [`Monitor`] over letters `2^AP`, [`BoundMonitor`] over world masks.

use std::fmt;

use super::ast::Formula;
use super::compile::{self, Budget, Construction, Dfa};
use super::error::LtlError;
use super::parser::parse;
use crate::predicates::Predicate;

/// The LTL3 verdict of a finite prefix.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Verdict {
    /// Every infinite continuation satisfies the formula.
    Accept = 0,
    /// Every infinite continuation violates the formula.
    Reject = 1,
    /// Some continuations satisfy it and some violate it.
    Undecided = 2,
}

impl Verdict {
    pub const fn as_str(self) -> &'static str {
        match self {
            Verdict::Accept => "accept",
            Verdict::Reject => "reject",
            Verdict::Undecided => "undecided",
        }
    }
}

impl fmt::Display for Verdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The most states a `u8` state id names (ids `0..=254`; 255 is reserved as "no state").
pub const MAX_STATES: usize = 255;

/// A minimal deterministic LTL3 monitor over letters `0..2^k` (bit `i` = `propositions()[i]`).
#[derive(Clone, Debug)]
pub struct Monitor {
    source: String,
    formula: Formula,
    props: Vec<String>,
    /// `2^k`.
    letters: usize,
    /// `table[state * letters + letter]`.
    table: Vec<u8>,
    verdicts: Vec<Verdict>,
}

impl Monitor {
    /// Parses and compiles with the default [`Budget`].
    pub fn compile(src: &str) -> Result<Monitor, LtlError> {
        Monitor::compile_with(src, &Budget::default())
    }

    /// Parses and compiles with an explicit size budget.
    pub fn compile_with(src: &str, budget: &Budget) -> Result<Monitor, LtlError> {
        Monitor::compile_parts(src, budget).map(|(m, _)| m)
    }

    /// The monitor and the tableau it came from (for [`super::analyze`]).
    pub(super) fn compile_parts(src: &str, budget: &Budget) -> Result<(Monitor, Construction), LtlError> {
        let formula = parse(src)?;
        let props = formula.propositions();
        let c = compile::construct(&formula, &props, budget)?;
        let dfa = compile::determinise(&c, 1usize << props.len(), budget)?;
        Ok((Monitor::from_dfa(src, formula, props, &dfa)?, c))
    }

    fn from_dfa(src: &str, formula: Formula, props: Vec<String>, d: &Dfa) -> Result<Monitor, LtlError> {
        if d.num_states() > MAX_STATES {
            return Err(LtlError::TooManyStates {
                states: d.num_states(),
            });
        }
        Ok(Monitor {
            source: src.to_string(),
            formula,
            props,
            letters: d.letters,
            table: d.table.iter().map(|&s| s as u8).collect(),
            verdicts: d.verdicts.clone(),
        })
    }

    /// The formula text as given.
    pub fn source(&self) -> &str {
        &self.source
    }

    pub fn formula(&self) -> &Formula {
        &self.formula
    }

    /// Letter bit `i` is `propositions()[i]` (order of first occurrence in the formula).
    pub fn propositions(&self) -> &[String] {
        &self.props
    }

    pub fn num_states(&self) -> usize {
        self.verdicts.len()
    }

    /// `2^propositions().len()`.
    pub fn num_letters(&self) -> usize {
        self.letters
    }

    /// The state for the empty prefix.
    pub fn initial(&self) -> u8 {
        0
    }

    /// Successor of `state` on `letter`; letter bits beyond the propositions are ignored.
    #[inline]
    pub fn step(&self, state: u8, letter: u32) -> u8 {
        self.table[state as usize * self.letters + (letter as usize & (self.letters - 1))]
    }

    pub fn verdict(&self, state: u8) -> Verdict {
        self.verdicts[state as usize]
    }

    /// Runs the monitor over `letters` and returns the verdict after each prefix `1..=n`.
    pub fn verdicts<'a>(
        &'a self,
        letters: impl IntoIterator<Item = u32> + 'a,
    ) -> impl Iterator<Item = Verdict> + 'a {
        let mut s = self.initial();
        letters.into_iter().map(move |l| {
            s = self.step(s, l);
            self.verdict(s)
        })
    }

    pub fn to_hoa(&self) -> String {
        super::hoa::to_hoa(self)
    }
}

/// A [`Monitor`] re-indexed by the world's predicate masks (bits of `Predicate::bit`).
///
/// `table[(state << width) | (mask & low_bits)]` where `width` is one more than the highest
/// predicate bit the formula uses: one shift, one AND and one load per step.
#[derive(Clone, Debug)]
pub struct BoundMonitor {
    source: String,
    width: u32,
    low_bits: u32,
    table: Box<[u8]>,
    verdicts: Box<[Verdict]>,
    /// The reject state, or 255 when the formula can never be rejected.
    reject: u8,
}

impl BoundMonitor {
    /// Binds each proposition to `Predicate::from_name`; unknown names are an error.
    pub fn bind(m: &Monitor) -> Result<BoundMonitor, LtlError> {
        let bits = m
            .propositions()
            .iter()
            .map(|name| {
                Predicate::from_name(name)
                    .map(|p| p as u32)
                    .ok_or_else(|| LtlError::UnknownProposition { name: name.clone() })
            })
            .collect::<Result<Vec<u32>, _>>()?;
        let width = bits.iter().map(|b| b + 1).max().unwrap_or(0);
        let cols = 1usize << width;
        let mut table = vec![0u8; m.num_states() * cols];
        for s in 0..m.num_states() {
            for mask in 0..cols as u32 {
                let letter = bits
                    .iter()
                    .enumerate()
                    .filter(|&(_, &b)| mask & (1 << b) != 0)
                    .fold(0u32, |l, (i, _)| l | 1 << i);
                table[(s << width) | mask as usize] = m.step(s as u8, letter);
            }
        }
        let reject = (0..m.num_states())
            .find(|&s| m.verdict(s as u8) == Verdict::Reject)
            .map_or(u8::MAX, |s| s as u8);
        Ok(BoundMonitor {
            source: m.source().to_string(),
            width,
            low_bits: (cols - 1) as u32,
            table: table.into_boxed_slice(),
            verdicts: m.verdicts.clone().into_boxed_slice(),
            reject,
        })
    }

    /// Parses, compiles and binds.
    pub fn compile(src: &str) -> Result<BoundMonitor, LtlError> {
        BoundMonitor::bind(&Monitor::compile(src)?)
    }

    pub fn initial(&self) -> u8 {
        0
    }

    pub fn num_states(&self) -> usize {
        self.verdicts.len()
    }

    /// Successor of `state` when the world's predicate mask is `mask`.
    #[inline]
    pub fn step_mask(&self, state: u8, mask: u32) -> u8 {
        self.table[((state as usize) << self.width) | (mask & self.low_bits) as usize]
    }

    pub fn verdict(&self, state: u8) -> Verdict {
        self.verdicts[state as usize]
    }

    /// Whether `state` is the (unique, absorbing) reject state.
    #[inline]
    pub fn is_reject(&self, state: u8) -> bool {
        state == self.reject
    }

    /// `states[i] = step_mask(states[i], masks[i])` for every world `i`.
    ///
    /// # Panics
    /// If the slices differ in length.
    pub fn step_batch(&self, states: &mut [u8], masks: &[u32]) {
        assert_eq!(states.len(), masks.len(), "one mask per world");
        let (table, width, low) = (&*self.table, self.width, self.low_bits);
        for (s, &m) in states.iter_mut().zip(masks) {
            *s = table[((*s as usize) << width) | (m & low) as usize];
        }
    }

    /// The formula text.
    pub fn source(&self) -> &str {
        &self.source
    }
}
