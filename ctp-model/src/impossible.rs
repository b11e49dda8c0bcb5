//! What a static check reports: one impossibility of the fixed data
//! ([`crate::statics`], [`crate::approach`]).

/// One impossibility, for people: the term, the vehicle and the bound or
/// obstacle.
#[derive(Clone, Debug, PartialEq)]
pub struct Impossible {
    /// Term (or condition) name.
    pub term: String,
    /// Vehicle name.
    pub vehicle: String,
    /// What is wrong.
    pub message: String,
}

impl std::fmt::Display for Impossible {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} of {}: {}", self.term, self.vehicle, self.message)
    }
}
