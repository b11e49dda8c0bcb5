//! Errors of reading and validating a scenario, and the JSON helpers that
//! turn serde_json's errors into them.

use std::path::PathBuf;

/// A number as `{}` prints it, unless that is longer than 16 characters
/// (`1e-300` rather than 300 zeros): for messages.
#[derive(Clone, Copy, Debug)]
pub struct Num(pub f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let plain = format!("{}", self.0);
        if plain.len() > 16 {
            write!(f, "{:e}", self.0)
        } else {
            f.write_str(&plain)
        }
    }
}

/// Errors from reading or validating a scenario. Every validation message
/// starts with the field path (e.g. `vehicles[1].target`) and names the value.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario file {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// JSON syntax error, or a key/type mismatch with the schema (unknown
    /// key, missing key, wrong type). `origin` is the file path or `<string>`.
    #[error("{origin}: line {line}, column {column}: {message}")]
    Json {
        origin: String,
        line: usize,
        column: usize,
        message: String,
    },
    /// Serialisation failed (only possible for non-finite numbers).
    #[error("cannot write scenario: {0}")]
    Serialize(String),
    /// A number that must be finite is NaN or infinite.
    #[error("{path}: {} is not finite", Num(*value))]
    NotFinite { path: String, value: f64 },
    /// A `[min, max]` pair with min > max.
    #[error("{path}: min {} > max {}", Num(*min), Num(*max))]
    MinAboveMax { path: String, min: f64, max: f64 },
    /// A value that must be > 0.
    #[error("{path}: {} must be positive", Num(*value))]
    NotPositive { path: String, value: f64 },
    /// A value that must be >= 0.
    #[error("{path}: {} must not be negative", Num(*value))]
    Negative { path: String, value: f64 },
    /// A value outside an allowed interval.
    #[error("{path}: {} is outside {what} [{}, {}]", Num(*value), Num(*min), Num(*max))]
    OutOfRange {
        path: String,
        value: f64,
        what: String,
        min: f64,
        max: f64,
    },
    /// A reference to a name that does not exist.
    #[error("{path}: {value:?} is not a {kind} (known: {known})")]
    UnknownName {
        path: String,
        value: String,
        kind: &'static str,
        known: String,
    },
    /// A name used twice in one list.
    #[error("{path}: duplicate name {name:?} (first at {first})")]
    DuplicateName {
        path: String,
        name: String,
        first: String,
    },
    /// Any other rule; the message names the value and the rule.
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
}

impl ScenarioError {
    /// The field path the error is about (`None` for I/O, JSON and
    /// serialisation errors, which carry a file/line instead).
    pub fn field_path(&self) -> Option<&str> {
        match self {
            ScenarioError::Io { .. } | ScenarioError::Json { .. } | ScenarioError::Serialize(_) => {
                None
            }
            ScenarioError::NotFinite { path, .. }
            | ScenarioError::MinAboveMax { path, .. }
            | ScenarioError::NotPositive { path, .. }
            | ScenarioError::Negative { path, .. }
            | ScenarioError::OutOfRange { path, .. }
            | ScenarioError::UnknownName { path, .. }
            | ScenarioError::DuplicateName { path, .. }
            | ScenarioError::Invalid { path, .. } => Some(path),
        }
    }
}

/// serde_json's message without its trailing " at line L column C".
pub(crate) fn json_message(e: &serde_json::Error) -> String {
    let full = e.to_string();
    let suffix = format!(" at line {} column {}", e.line(), e.column());
    full.strip_suffix(&suffix).unwrap_or(&full).to_string()
}

/// The text without a leading UTF-8 byte-order mark (editors on some
/// systems write one; JSON readers must accept it).
pub(crate) fn strip_bom(s: &str) -> &str {
    s.strip_prefix('\u{feff}').unwrap_or(s)
}

pub(crate) fn json_error(origin: &str, e: &serde_json::Error) -> ScenarioError {
    ScenarioError::Json {
        origin: origin.to_string(),
        line: e.line(),
        column: e.column(),
        message: json_message(e),
    }
}
