//! Placeholder: being written (see issue 3).
use crate::api::*;
use ctp_autodiff::Nlp;

/// Backend.
pub struct Sqp;

impl Solver for Sqp {
    fn name(&self) -> &'static str {
        "sqp"
    }
    fn solve(&self, _: &dyn Nlp, _: &Settings, _: Option<&WarmStart>) -> Result<Outcome, SolverError> {
        Err(SolverError::Unavailable("sqp: not implemented yet".into()))
    }
}
