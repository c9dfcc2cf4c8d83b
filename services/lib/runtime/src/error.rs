//! Why a file of a run could not be read or written, as values a caller
//! can match: the file, the action, the line of a bad row; and a value of
//! a deployment or a scenario refused, by its key.

use std::path::{Path, PathBuf};

/// A run's file (results, histogram, recorded samples and poses, the run
/// file) that could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// The operating system refused.
    #[error("{action} {}: {source}", path.display())]
    Io {
        /// What was being done: `reading`, `creating`, `writing`.
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Its content is not what the reader expects.
    #[error("{}{}: {message}", path.display(), line.map_or(String::new(), |l| format!(": line {l}")))]
    Format {
        /// The file.
        path: PathBuf,
        /// The line (1-based) of the fault, when it has one.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
}

impl FileError {
    /// The [`FileError::Io`] of `action` on `path`, for `map_err`.
    pub fn io(action: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.to_path_buf();
        move |source| Self::Io {
            action,
            path,
            source,
        }
    }

    /// A [`FileError::Format`] of `path`.
    pub fn format(path: &Path, line: Option<usize>, message: impl std::fmt::Display) -> Self {
        Self::Format {
            path: path.to_path_buf(),
            line,
            message: message.to_string(),
        }
    }
}

/// A deployment value refused: its key and what is wrong with it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("key `{key}`: {message}")]
pub struct Invalid {
    /// The key, dotted from the file's top (`controller.phase_us`,
    /// `faults[0].topic`, `rotors.*` for the table as a whole).
    pub key: String,
    /// What is wrong with its value.
    pub message: String,
}

/// An [`Invalid`] for `key`.
pub fn invalid(key: impl Into<String>, message: impl Into<String>) -> Invalid {
    Invalid {
        key: key.into(),
        message: message.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_format_error_names_the_file_and_its_line() {
        let e = FileError::format(Path::new("/r/imu.csv"), Some(7), "expected 8 columns");
        assert_eq!(e.to_string(), "/r/imu.csv: line 7: expected 8 columns");
        let e = FileError::format(Path::new("/r/imu.csv"), None, "empty file");
        assert_eq!(e.to_string(), "/r/imu.csv: empty file");
        let io = std::io::Error::from(std::io::ErrorKind::NotFound);
        let e = FileError::io("reading", Path::new("/r/x.json"))(io);
        assert!(matches!(
            e,
            FileError::Io {
                action: "reading",
                ..
            }
        ));
        assert!(e.to_string().starts_with("reading /r/x.json: "), "{e}");
    }
}
