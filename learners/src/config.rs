//! Loading the learners' TOML configs with errors that name the file, the key and the line.

use std::path::Path;

use serde::de::DeserializeOwned;

use crate::Error;

/// Parse `text` (the contents of `path`) as a config `T`; unknown keys are errors.
pub fn parse_toml<T: DeserializeOwned>(text: &str, path: &Path) -> Result<T, Error> {
    toml::from_str(text).map_err(|e| {
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
        let key = e.span().and_then(|s| {
            let line_text = text[..s.start.min(text.len())].lines().last().unwrap_or("");
            let rest = &text[s.start.min(text.len())..];
            let full = format!("{line_text}{}", rest.lines().next().unwrap_or(""));
            full.split('=')
                .next()
                .map(|k| k.trim().to_string())
                .filter(|k| !k.is_empty())
        });
        Error::Config {
            path: path.to_path_buf(),
            line,
            key,
            message: e.message().to_string(),
        }
    })
}

/// Read and parse the config file at `path`.
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T, Error> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    parse_toml(&text, path)
}
