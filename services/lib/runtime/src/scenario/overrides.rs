//! A scenario's parameters overridden from a file (`--params`) and from
//! `--param key=value` pairs, and printed as TOML (`--print-params`); the
//! errors name the file and line or the pair.

use super::ScenarioConfig;

impl ScenarioConfig {
    /// The parameters as TOML (what `--print-params` prints), with each key
    /// left to its derived default (`inertia`, `drag_area`) as a comment
    /// giving that default's value and rule, so that every key is listed.
    pub fn to_toml(&self) -> Result<String, ParamError> {
        let mut text = toml::to_string(self).map_err(ParamError::Encode)?;
        let mut unset = Vec::new();
        if self.inertia.is_none() {
            let j = 2.0 / 3.0 * self.mass * self.radius.powi(2);
            unset.push(format!(
                "# inertia = [[{j}, 0.0, 0.0], [0.0, {j}, 0.0], [0.0, 0.0, {j}]]  \
                 (kg·m², body frame; unset: the thin shell (2/3) m R² I₃, from mass and radius)"
            ));
        }
        if self.drag_area.is_none() {
            let a = std::f64::consts::PI * self.radius.powi(2);
            unset.push(format!("# drag_area = {a}  (m²; unset: πR², from radius)"));
        }
        if !unset.is_empty() {
            // Before the first table: a top-level key after one would be
            // read as that table's.
            let at = text.find("\n[").map_or(text.len(), |i| i + 1);
            text.insert_str(at, &(unset.join("\n") + "\n"));
        }
        Ok(text)
    }

    /// Applies overrides: first the TOML file `file` (if any), then each
    /// `key=value` (value in TOML syntax; a bare word is a string). Unknown
    /// keys fail with their name.
    pub fn with_overrides(
        &self,
        file: Option<&std::path::Path>,
        pairs: &[String],
    ) -> Result<Self, ParamError> {
        let mut table = toml::Table::try_from(self).map_err(ParamError::Encode)?;
        if let Some(path) = file {
            let text = std::fs::read_to_string(path).map_err(|source| ParamError::Read {
                path: path.to_path_buf(),
                source,
            })?;
            let over: toml::Table = text.parse().map_err(|e: toml::de::Error| {
                let line = e
                    .span()
                    .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
                ParamError::File {
                    path: path.to_path_buf(),
                    line,
                    message: e.to_string(),
                }
            })?;
            for (k, v) in over {
                table.insert(k, v);
            }
            let cfg: Self = toml::Value::Table(table.clone()).try_into().map_err(|e| {
                // The merged table has no positions: find the line of the
                // key the error names in the file itself.
                let message = e.to_string();
                let line = message
                    .split('`')
                    .nth(1)
                    .and_then(|key| line_of_key(&text, key));
                ParamError::File {
                    path: path.to_path_buf(),
                    line,
                    message,
                }
            })?;
            table = toml::Table::try_from(&cfg).map_err(ParamError::Encode)?;
        }
        for pair in pairs {
            let (key, value) = pair
                .split_once('=')
                .ok_or_else(|| ParamError::pair(pair, "expected key=value"))?;
            let key = key.trim();
            let value: toml::Value = match format!("v = {value}").parse::<toml::Table>() {
                Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(value.into())),
                Err(_) => toml::Value::String(value.trim().into()),
            };
            set_dotted(&mut table, key, value).map_err(|e| ParamError::pair(pair, e))?;
            let check: Result<Self, _> = toml::Value::Table(table.clone()).try_into();
            if let Err(e) = check {
                let hint = if key.ends_with(".kind") {
                    " (a new kind needs its own fields: give the whole table, e.g. \
                     --param 'terrain={kind=\"plane\", height=0.0}')"
                } else {
                    ""
                };
                return Err(ParamError::pair(pair, format!("{e}{hint}")));
            }
        }
        toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| ParamError::Merged(e.to_string()))
    }
}

/// Why a scenario's parameter overrides (`--params FILE`, `--param
/// key=value`) were refused.
#[derive(Debug, thiserror::Error)]
pub enum ParamError {
    /// The parameter file could not be read.
    #[error("reading parameter file {}: {source}", path.display())]
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The parameter file is not TOML, or names a key or value the
    /// scenario does not have.
    #[error("parameter file {}{}: {message}", path.display(), line.map_or(String::new(), |l| format!(", line {l}")))]
    File {
        /// The file.
        path: std::path::PathBuf,
        /// The line (1-based) of the key at fault, when it can be found.
        line: Option<usize>,
        /// The TOML reader's message.
        message: String,
    },
    /// A `--param` refused.
    #[error("--param `{pair}`: {message}")]
    Pair {
        /// The `key=value` given.
        pair: String,
        /// What is wrong.
        message: String,
    },
    /// The parameters together do not make a scenario.
    #[error("parameters: {0}")]
    Merged(String),
    /// The scenario could not be written as TOML.
    #[error("serialising the scenario: {0}")]
    Encode(#[from] toml::ser::Error),
}

impl ParamError {
    fn pair(pair: &str, message: impl std::fmt::Display) -> Self {
        Self::Pair {
            pair: pair.to_string(),
            message: message.to_string(),
        }
    }
}

fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let mut parts = key.split('.').peekable();
    let mut t = table;
    while let Some(part) = parts.next() {
        if part.is_empty() {
            return Err(format!("empty key segment in `{key}`"));
        }
        if parts.peek().is_none() {
            // Another `kind` is another variant: none of the old one's
            // fields carry over.
            if part == "kind" && t.get("kind").is_some_and(|k| *k != value) {
                t.clear();
            }
            t.insert(part.to_string(), value);
            return Ok(());
        }
        let entry = t
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry
            .as_table_mut()
            .ok_or_else(|| format!("key `{part}` in `{key}` is not a table"))?;
    }
    Ok(())
}

/// The 1-based line of `text` where `key` is assigned (`key = …`, also
/// inside inline tables) or opens a table (`[key]`).
fn line_of_key(text: &str, key: &str) -> Option<usize> {
    text.lines()
        .position(|l| {
            let l = l.trim_start();
            l.starts_with(&format!("[{key}]"))
                || l.split([',', '{'])
                    .any(|part| part.trim_start().split(['=', ' ']).next() == Some(key))
        })
        .map(|i| i + 1)
}
