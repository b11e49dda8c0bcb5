//! Reading and writing the scenario file (JSON, `scenarios/README.md`).

use super::{json_error, strip_bom, Scenario, ScenarioError};

impl Scenario {
    /// Parse without validating (for tools that want to report every
    /// problem via [`Scenario::validation_errors`]).
    pub fn from_json_str_unvalidated(s: &str) -> Result<Scenario, ScenarioError> {
        Self::parse_json(s, "<string>")
    }

    /// Parse the JSON of a scenario file (`origin`: its path, or
    /// `<string>`), checking no rule beyond the schema's keys and types.
    pub(crate) fn parse_json(s: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        serde_json::from_str(strip_bom(s)).map_err(|e| json_error(origin, &e))
    }

    /// Pretty JSON in the file schema; `from_json_str(to_json_string())`
    /// gives back an equal scenario. Fails only on non-finite numbers.
    pub fn to_json_string(&self) -> Result<String, ScenarioError> {
        if let Some(e) = self
            .schema_errors()
            .into_iter()
            .find(|e| matches!(e, ScenarioError::NotFinite { .. }))
        {
            return Err(ScenarioError::Serialize(e.to_string()));
        }
        serde_json::to_string_pretty(self).map_err(|e| ScenarioError::Serialize(e.to_string()))
    }
}
