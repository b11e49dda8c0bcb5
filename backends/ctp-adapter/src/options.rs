//! An adapter's `KEY=VALUE` options ([`ctp_solvers::Settings::options`])
//! under ctp's option policy ([`ctp_solvers::options`]): a key the table
//! does not know, or a value of the wrong type or out of range, is an
//! [`SolverError::InvalidSetting`] naming the option and listing every key
//! of the backend. Each [`Spec`]'s `default` is the one copy of that
//! default: [`Options::get`] parses it when the option is not given.

use ctp_solvers::options::{known_keys, parse_value, Spec, Value};
use ctp_solvers::SolverError;

/// Parsed options of one backend.
#[derive(Clone, Debug)]
pub struct Options {
    table: &'static [Spec],
    given: Vec<(&'static str, Value)>,
}

impl Options {
    /// Parse `options` against `table` (`backend` names it in errors).
    pub fn parse(
        backend: &str,
        table: &'static [Spec],
        options: &[(String, String)],
    ) -> Result<Self, SolverError> {
        let mut given = Vec::new();
        for (k, v) in options {
            let key = k.trim();
            let spec = table.iter().find(|s| s.name == key).ok_or_else(|| {
                SolverError::InvalidSetting {
                    name: "options",
                    reason: format!(
                        "unknown {backend} option `{key}` (known: {})",
                        known_keys(table)
                    ),
                }
            })?;
            let value = parse_value(spec, v).map_err(|e| SolverError::InvalidSetting {
                name: "options",
                reason: format!(
                    "{backend} option `{key}`: {e} (known: {})",
                    known_keys(table)
                ),
            })?;
            given.retain(|(n, _)| *n != spec.name);
            given.push((spec.name, value));
        }
        Ok(Self { table, given })
    }

    /// The value of `key`: the given one, else the table's default.
    ///
    /// # Panics
    /// When `key` is not in the table or its default does not parse (a bug
    /// in the adapter's table, caught by its tests).
    pub fn get(&self, key: &str) -> Value {
        if let Some((_, v)) = self.given.iter().find(|(n, _)| *n == key) {
            return v.clone();
        }
        let spec = self
            .table
            .iter()
            .find(|s| s.name == key)
            .unwrap_or_else(|| panic!("option `{key}` is not in the table"));
        parse_value(spec, spec.default).unwrap_or_else(|e| panic!("default of option `{key}`: {e}"))
    }

    /// A real or integer option.
    pub fn f64(&self, key: &str) -> f64 {
        self.get(key).as_f64()
    }

    /// An integer option as a count.
    pub fn usize(&self, key: &str) -> usize {
        self.get(key).as_f64() as usize
    }

    /// A word option.
    pub fn word(&self, key: &str) -> String {
        self.get(key).as_str().to_string()
    }
}

/// Check that every default of `table` parses (for the adapter's tests).
pub fn check_table(table: &'static [Spec]) -> Result<(), String> {
    for s in table {
        parse_value(s, s.default).map_err(|e| format!("default of `{}`: {e}", s.name))?;
    }
    Ok(())
}
