//! Closed sets of named values (option sets, priors, protocols, ...): one table per enum
//! gives its names, aliases and help, which configs parse and the command line lists, so the
//! library needs no command-line crate.

/// One value of a `Named` enum.
#[derive(Clone, Copy, Debug)]
pub struct Choice<T: 'static> {
    pub name: &'static str,
    /// Other names that parse to the same value.
    pub aliases: &'static [&'static str],
    pub help: &'static str,
    pub value: T,
}

/// An enum whose values have names (`CHOICES`, in the order help lists them).
pub trait Named: Copy + PartialEq + Send + Sync + 'static {
    const CHOICES: &'static [Choice<Self>];

    fn name(self) -> &'static str {
        Self::CHOICES
            .iter()
            .find(|c| c.value == self)
            .map_or("?", |c| c.name)
    }

    /// The value named `s` (a name or an alias, exact).
    fn from_name(s: &str) -> Option<Self> {
        Self::CHOICES
            .iter()
            .find(|c| c.name == s || c.aliases.contains(&s))
            .map(|c| c.value)
    }

    /// "a, b, c": the names, for error messages.
    fn names() -> String {
        Self::CHOICES
            .iter()
            .map(|c| c.name)
            .collect::<Vec<_>>()
            .join(", ")
    }
}
