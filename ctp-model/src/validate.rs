//! A scenario checked whole: the rules of the file schema
//! ([`Scenario::schema_errors`], [`crate::scenario`], plain data) and every
//! user term compiled ([`crate::expr::validate_specs`]). The schema does
//! not know the term compiler; this layer, above both, gives [`Scenario`]
//! its validating constructors ([`Scenario::load`],
//! [`Scenario::from_json_str`]) and [`Scenario::validate`].

use crate::expr::validate_specs;
use crate::scenario::{Scenario, ScenarioError};
use std::path::Path;

impl Scenario {
    /// Parse and validate.
    pub fn from_json_str(s: &str) -> Result<Scenario, ScenarioError> {
        Self::parse_validated(s, "<string>")
    }

    /// Read, parse and validate a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Scenario, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse_validated(&text, &path.display().to_string())
    }

    fn parse_validated(s: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        let sc = Self::parse_json(s, origin)?;
        sc.validate()?;
        Ok(sc)
    }

    /// Check every rule of `scenarios/README.md`; returns the first error.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        match self.validation_errors().into_iter().next() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// Every rule violation, in a fixed order (empty if valid): the
    /// schema's ([`Scenario::schema_errors`]), then each user term that
    /// does not compile (`terms[i]: term 'name': ...`).
    pub fn validation_errors(&self) -> Vec<ScenarioError> {
        let mut errors = self.schema_errors();
        let names: Vec<&str> = self.vehicles.iter().map(|v| v.name.as_str()).collect();
        for (i, e) in validate_specs(&self.terms, &names, self.gravity) {
            errors.push(ScenarioError::Invalid {
                path: format!("terms[{i}]"),
                message: e.to_string(),
            });
        }
        errors
    }
}
