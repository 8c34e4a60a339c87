//! The one error type of the LTL module.

/// Everything that can go wrong between a formula's text and a bound monitor.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LtlError {
    /// The text is not a formula. `line`/`column` are 1-based (column counts characters).
    #[error("syntax error at line {line}, column {column}: {message}\n  {snippet}\n  {caret}")]
    Syntax {
        line: usize,
        column: usize,
        message: String,
        /// The offending source line, verbatim.
        snippet: String,
        /// Spaces and a `^` under the offending column.
        caret: String,
    },
    /// The formula mentions more propositions than a letter (`u32`, one table per `2^AP`)
    /// can afford.
    #[error("formula has {found} propositions; at most {max} are supported")]
    TooManyPropositions { found: usize, max: usize },
    /// A construction exceeded its size budget (it would not finish in reasonable time).
    #[error("formula too large to compile: {what} exceeded the budget of {limit}")]
    Budget { what: &'static str, limit: usize },
    /// The minimal monitor needs more states than a `u8` state id can name.
    #[error("minimal monitor has {states} states; at most 255 fit in a u8 state id")]
    TooManyStates { states: usize },
    /// A proposition has no predicate bit in the world (`Predicate::from_name`).
    #[error("unknown proposition `{name}`: the world labels no predicate by that name")]
    UnknownProposition { name: String },
}
