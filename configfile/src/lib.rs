//! TOML config files read with errors that name the file, the line, the column and the key.
//!
//! The one helper every config of the workspace goes through: the engine's (world, scenarios),
//! the planner's and the learners' (DDPG, DQN). Unknown keys are rejected by each config
//! struct's `#[serde(deny_unknown_fields)]`; this crate turns toml's error into a message in the
//! compiler's `file:line:column: message` form, with the offending line quoted under it, and
//! keeps the line and key for callers that check them.
//!
//! ```
//! #[derive(serde::Deserialize, Debug)]
//! #[serde(deny_unknown_fields)]
//! struct C {
//!     gamma: f32,
//! }
//! let e = tamp_configfile::parse::<C>("gamma = 0.9\ngama = 1\n", "c.toml").unwrap_err();
//! assert_eq!(e.line(), Some(2));
//! assert!(e.to_string().starts_with("c.toml:2:1: unknown field `gama`"));
//! ```

use std::fmt;
use std::path::Path;

use serde::de::DeserializeOwned;

/// A config file that could not be read or parsed.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The file could not be read.
    #[error("{file}: {source}")]
    Io {
        /// The file, as given.
        file: String,
        #[source]
        source: std::io::Error,
    },
    /// The text is not TOML, or not the config's shape.
    #[error("{0}")]
    Parse(ParseError),
}

impl Error {
    /// The 1-based line of a parse error, when toml knows it.
    pub fn line(&self) -> Option<usize> {
        match self {
            Error::Parse(p) => p.at.map(|(line, _)| line),
            Error::Io { .. } => None,
        }
    }

    /// The key on the offending line (`name` of `name = value`), when there is one.
    pub fn key(&self) -> Option<&str> {
        match self {
            Error::Parse(p) => p.key.as_deref(),
            Error::Io { .. } => None,
        }
    }
}

/// Where and why a config's text failed to parse.
#[derive(Debug)]
pub struct ParseError {
    /// The file, as given (for messages only).
    pub file: String,
    /// 1-based line and column of the offending text, when toml knows them.
    pub at: Option<(usize, usize)>,
    /// The key on the offending line, when the line is `key = value`.
    pub key: Option<String>,
    /// toml's message, without its position.
    pub message: String,
    /// The offending line, verbatim.
    pub source_line: Option<String>,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let Some((line, column)) = self.at else {
            return write!(f, "{}: {}", self.file, self.message);
        };
        write!(f, "{}:{line}:{column}: ", self.file)?;
        // A type error's span is the value; say whose value it is.
        if let Some(key) = &self.key
            && !self.message.contains(&format!("`{key}`"))
        {
            write!(f, "key `{key}`: ")?;
        }
        write!(f, "{}", self.message)?;
        if let Some(text) = &self.source_line {
            let number = line.to_string();
            let pad = " ".repeat(number.len());
            let caret = " ".repeat(column.saturating_sub(1));
            write!(f, "\n {number} | {text}\n {pad} | {caret}^")?;
        }
        Ok(())
    }
}

/// Parse `text` (the contents of `file`, named in messages) as a `T`.
pub fn parse<T: DeserializeOwned>(text: &str, file: &str) -> Result<T, Error> {
    toml::from_str(text).map_err(|e| Error::Parse(locate(text, file, &e)))
}

/// Read the file at `path` and parse it as a `T`.
pub fn read<T: DeserializeOwned>(path: &Path) -> Result<T, Error> {
    let file = path.display().to_string();
    let text = read_text(path)?;
    parse(&text, &file)
}

/// Read the file at `path` as text, with the error this crate gives for it.
pub fn read_text(path: &Path) -> Result<String, Error> {
    std::fs::read_to_string(path).map_err(|source| Error::Io {
        file: path.display().to_string(),
        source,
    })
}

fn locate(text: &str, file: &str, e: &toml::de::Error) -> ParseError {
    let message = e.message().trim_end().to_string();
    let Some(span) = e.span() else {
        return ParseError {
            file: file.to_string(),
            at: None,
            key: None,
            message,
            source_line: None,
        };
    };
    // toml's spans are byte offsets; a span at the end of the text points past its last line.
    let start = text.floor_char_boundary(span.start);
    let line_start = text[..start].rfind('\n').map_or(0, |i| i + 1);
    let line_end = text[start..].find('\n').map_or(text.len(), |i| start + i);
    let line_text = text[line_start..line_end].trim_end_matches('\r');
    let line = text[..start].matches('\n').count() + 1;
    let column = text[line_start..start].chars().count() + 1;
    let key = line_text
        .split_once('=')
        .map(|(k, _)| k.trim().to_string())
        .filter(|k| !k.is_empty() && !k.starts_with('#') && !k.starts_with('['));
    ParseError {
        file: file.to_string(),
        at: Some((line, column)),
        key,
        message,
        source_line: Some(line_text.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct C {
        gamma: f32,
        #[serde(default)]
        table: Option<T>,
    }

    #[derive(serde::Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct T {
        width: u32,
    }

    fn err(text: &str) -> Error {
        parse::<C>(text, "c.toml").unwrap_err()
    }

    #[test]
    fn unknown_key_names_line_column_and_key() {
        let e = err("gamma = 0.9\n\n  gama = 1\n");
        assert_eq!(e.line(), Some(3));
        assert_eq!(e.key(), Some("gama"));
        let s = e.to_string();
        assert!(s.starts_with("c.toml:3:3: unknown field `gama`"), "{s}");
        assert!(s.ends_with(" 3 |   gama = 1\n   |   ^"), "{s}");
    }

    #[test]
    fn wrong_type_names_the_key_whose_value_it_is() {
        let e = err("gamma = \"fast\"\n");
        assert_eq!((e.line(), e.key()), (Some(1), Some("gamma")));
        let s = e.to_string();
        assert!(s.starts_with("c.toml:1:9: key `gamma`: invalid type"), "{s}");
    }

    #[test]
    fn errors_inside_tables_and_at_the_end_are_located() {
        let e = err("gamma = 1.0\n[table]\nwidth = -3\n");
        assert_eq!((e.line(), e.key()), (Some(3), Some("width")));
        // A missing field is reported at the table or file it is missing from.
        let e = err("[table]\nwidth = 3\n");
        assert!(e.to_string().contains("missing field `gamma`"), "{e}");
        // Syntax errors, with multi-byte text before them.
        let e = err("# é\ngamma = = 1\n");
        assert_eq!(e.line(), Some(2), "{e}");
    }

    #[test]
    fn a_missing_file_names_it() {
        let e = read::<C>(Path::new("/nonexistent/c.toml")).unwrap_err();
        assert!(matches!(e, Error::Io { .. }));
        assert!(e.to_string().starts_with("/nonexistent/c.toml: "), "{e}");
    }
}
