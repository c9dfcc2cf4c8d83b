//! Why a deployment was refused, as values a caller can match: the file,
//! the line of a syntax error, the key of a bad value.

pub use crate::error::{Invalid, invalid};

/// Why a deployment file was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("reading {file}: {source}")]
    Read {
        /// The file, with what it is (`deployment file deploy/sim.toml`).
        file: String,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Not TOML, an unknown key or a value of the wrong type: the TOML
    /// reader's message, which shows the line.
    #[error("{file}: {message}")]
    Syntax {
        /// The file (or the files laid over each other).
        file: String,
        /// The line of the fault (1-based), when the reader gives its place.
        line: Option<usize>,
        /// The reader's message.
        message: String,
    },
    /// A value out of its range, or keys that do not go together.
    #[error("{file}: {invalid}")]
    Value {
        /// The file (or the files laid over each other).
        file: String,
        /// The key and what is wrong.
        invalid: Invalid,
    },
}

impl ConfigError {
    /// A TOML error of `text` (named `file`), with its line.
    pub fn syntax(file: &str, text: &str, e: &toml::de::Error) -> Self {
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
        Self::Syntax {
            file: file.to_string(),
            line,
            message: e.to_string(),
        }
    }

    /// The key of a refused value, if that is what it is.
    pub fn key(&self) -> Option<&str> {
        match self {
            Self::Value { invalid, .. } => Some(&invalid.key),
            _ => None,
        }
    }
}
