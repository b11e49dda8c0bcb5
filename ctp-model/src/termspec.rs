//! The `terms` entries of a scenario file as plain data: what a user term
//! is (its name, kind, expression text, bounds, units, weight, vehicles and
//! constants), read and written by serde with the rest of the file schema
//! ([`crate::scenario`]). Checking and compiling a term is the layer above:
//! [`crate::expr`] (`compile_spec`, `term_set`), which `Scenario::load`
//! runs ([`crate::validate`]).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Where an expression term holds, or what it costs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TermKind {
    /// At every time (collocation points, refinement points, 20x grid).
    Path,
    /// At tau = 0.
    Initial,
    /// At tau = 1.
    Terminal,
    /// `weight * integral_0^1 expr dtau` (the mean over the mission).
    RunningCost,
    /// `weight * expr` at tau = 1.
    TerminalCost,
    /// `weight * expr(T)`: reads the duration `T` only.
    DurationCost,
    /// Between every pair of aircraft at common true times.
    Pairwise,
}

impl TermKind {
    /// A cost (weight, no bounds).
    pub fn is_cost(self) -> bool {
        matches!(
            self,
            TermKind::RunningCost | TermKind::TerminalCost | TermKind::DurationCost
        )
    }
    /// Name in files.
    pub fn name(self) -> &'static str {
        match self {
            TermKind::Path => "path",
            TermKind::Initial => "initial",
            TermKind::Terminal => "terminal",
            TermKind::RunningCost => "running_cost",
            TermKind::TerminalCost => "terminal_cost",
            TermKind::DurationCost => "duration_cost",
            TermKind::Pairwise => "pairwise",
        }
    }
}

/// One user term of a scenario file (`terms[]`, `scenarios/README.md`,
/// "Expression terms").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TermSpec {
    /// Term name (row names `{vehicle}.{name}[{where}]`).
    pub name: String,
    /// Where it holds or what it costs.
    pub kind: TermKind,
    /// The expression (SI units).
    pub expr: String,
    /// Lower bound of a constraint, in `units`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower: Option<f64>,
    /// Upper bound of a constraint, in `units`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upper: Option<f64>,
    /// Units of a constraint's value and bounds (one of
    /// [`crate::expr::UNITS`]); they
    /// set the row's scale.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub units: String,
    /// Weight of a cost (default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weight: Option<f64>,
    /// The vehicles it applies to (default: every vehicle; a pairwise term
    /// applies to pairs of two listed vehicles).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vehicles: Option<Vec<String>>,
    /// Named constants of the expression.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub constants: BTreeMap<String, f64>,
}

impl TermSpec {
    /// A path constraint `lower <= expr <= upper` (in `units`).
    pub fn path(
        name: &str,
        expr: &str,
        lower: Option<f64>,
        upper: Option<f64>,
        units: &str,
    ) -> Self {
        Self {
            name: name.into(),
            kind: TermKind::Path,
            expr: expr.into(),
            lower,
            upper,
            units: units.into(),
            weight: None,
            vehicles: None,
            constants: BTreeMap::new(),
        }
    }
    /// A cost of kind `kind` with weight `weight`.
    pub fn cost(name: &str, kind: TermKind, expr: &str, weight: f64) -> Self {
        Self {
            name: name.into(),
            kind,
            expr: expr.into(),
            lower: None,
            upper: None,
            units: String::new(),
            weight: Some(weight),
            vehicles: None,
            constants: BTreeMap::new(),
        }
    }
}
