//! Placeholder: being written (see issue 3).
use crate::api::*;
use ctp_autodiff::Nlp;

/// Backend.
pub struct Alm;

impl Solver for Alm {
    fn name(&self) -> &'static str {
        "alm"
    }
    fn solve(&self, _: &dyn Nlp, _: &Settings, _: Option<&WarmStart>) -> Result<Outcome, SolverError> {
        Err(SolverError::Unavailable("alm: not implemented yet".into()))
    }
}
