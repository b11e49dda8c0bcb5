//! One error type for the command and the library facade.

use thiserror::Error;

/// Everything that can go wrong before or around a solve. Each message
/// names what is wrong; the CLI prints it on one line (exit code 2).
#[derive(Debug, Error)]
pub enum CtpError {
    /// Bad scenario file.
    #[error("scenario: {0}")]
    Scenario(#[from] ctp_model::scenario::ScenarioError),
    /// Bad solution file.
    #[error("solution: {0}")]
    Solution(#[from] ctp_model::solution::SolutionError),
    /// The model could not be built.
    #[error("model: {0}")]
    Model(#[from] ctp_model::ModelError),
    /// Solver unavailable or misconfigured.
    #[error("solver: {0}")]
    Solver(#[from] ctp_solvers::SolverError),
    /// Terms not finite at the start of a stage, named with vehicle and
    /// time.
    #[error("{0}")]
    NonFinite(String),
    /// The fixed initial or terminal data make the mission impossible,
    /// found before any solve (term, vehicle and bound named).
    #[error("impossible mission (found before any solve): {0}")]
    Impossible(String),
    /// Inconsistent options.
    #[error("{0}")]
    Usage(String),
    /// A term that cannot be exported exactly, named.
    #[error("export: {0}")]
    Export(#[from] ctp_autodiff::RecordError),
    /// File output.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}
