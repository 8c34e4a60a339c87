//! LTL formulas: parser, compiler to three-valued (LTL3) monitors, vectorised monitor bank.
//!
//! Pipeline (Bauer, Leucker, Schallhart: "Runtime verification for LTL and TLTL", 2011):
//!
//! 1. [`parse`] reads Spot's syntax into a [`Formula`] (see [`parser`] for the grammar).
//! 2. [`nnf`] rewrites `phi` and `!phi` into hash-consed negation normal form over `U R X`.
//! 3. [`tableau`] expands both into one transition-based generalised Büchi automaton and
//!    marks every tableau state whose language is non-empty (SCC analysis).
//! 4. [`compile`] runs the subset construction on the non-empty states of both sides, in
//!    product, labels each product state with its LTL3 verdict (no live state for `phi`:
//!    reject; none for `!phi`: accept) and minimises the verdict-labelled Moore machine.
//! 5. [`Monitor`] holds the minimal table over letters `2^AP`; [`BoundMonitor`] re-indexes
//!    it by the world's predicate masks (`crate::predicates`) for batched stepping.
//!
//! The construction is exact: a verdict is `Accept` (resp. `Reject`) exactly when every
//! infinite continuation of the prefix satisfies (resp. violates) the formula.

mod analysis;
mod ast;
mod compile;
mod error;
mod hoa;
mod monitor;
mod nnf;
mod parser;
mod tableau;

pub use analysis::{Analysis, analyze};
pub use ast::{BinOp, Formula, UnOp};
pub use compile::Budget;
pub use error::LtlError;
pub use monitor::{BoundMonitor, Monitor, Verdict};
pub use parser::parse;
