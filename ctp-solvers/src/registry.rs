//! The open set of backends: the built-in ones plus any [`Solver`] a caller
//! registers.
//!
//! The pipeline, `compare`, suites and the bench look a backend up by name
//! in a [`Registry`], so a backend written in another crate runs through
//! multiresolution, refinement, the check, `compare` and suites without any
//! change to ctp:
//!
//! ```
//! use ctp_solvers::{Registry, Solver, Settings, Outcome, SolverError, WarmStart, Nlp};
//!
//! struct Mine;
//! impl Solver for Mine {
//!     fn name(&self) -> &'static str { "mine" }
//!     fn solve(&self, nlp: &dyn Nlp, s: &Settings, w: Option<&WarmStart>)
//!         -> Result<Outcome, SolverError> {
//!         // delegate, for the example's sake
//!         ctp_solvers::Registry::builtin().get("sqp")?.solve(nlp, s, w)
//!     }
//! }
//!
//! let mut reg = Registry::builtin();
//! reg.register(Box::new(Mine)).unwrap();
//! assert!(reg.names().contains(&"mine"));
//! assert!(reg.register(Box::new(Mine)).is_err()); // names are unique
//! ```

use crate::api::{Solver, SolverError};
use std::sync::Arc;

/// Why a known backend cannot be used in this build.
#[derive(Clone, Debug)]
struct Missing {
    name: &'static str,
    reason: String,
}

/// Backends by name. Cloning is cheap (the solvers are shared); backends
/// are stateless between solves, so one registry serves every thread.
#[derive(Clone)]
pub struct Registry {
    solvers: Vec<Arc<dyn Solver>>,
    missing: Vec<Missing>,
}

impl std::fmt::Debug for Registry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Registry")
            .field("solvers", &self.names())
            .field(
                "missing",
                &self.missing.iter().map(|m| m.name).collect::<Vec<_>>(),
            )
            .finish()
    }
}

impl Default for Registry {
    /// The built-in backends ([`Registry::builtin`]).
    fn default() -> Self {
        Self::builtin()
    }
}

impl Registry {
    /// A registry with no backend.
    pub fn empty() -> Self {
        Self {
            solvers: Vec::new(),
            missing: Vec::new(),
        }
    }

    /// The built-in backends: `sqp`, `ipopt` (when compiled with the
    /// `ipopt` feature; otherwise known by name, with the reason it is
    /// missing) and `alm`.
    pub fn builtin() -> Self {
        let mut r = Self::empty();
        r.solvers.push(Arc::new(crate::sqp::Sqp));
        #[cfg(feature = "ipopt")]
        r.solvers.push(Arc::new(crate::ipopt::Ipopt));
        #[cfg(not(feature = "ipopt"))]
        r.missing.push(Missing {
            name: "ipopt",
            reason: "solver `ipopt` is not compiled in: rebuild with `--features ipopt` \
                     (needs Debian's coinor-libipopt-dev)"
                .into(),
        });
        r.solvers.push(Arc::new(crate::alm::Alm));
        r
    }

    /// Add a backend (behind [`crate::budget::Enforced`] unless it
    /// enforces the evaluation budget itself). Refused when a backend of the same name is already
    /// registered (a name that was only known as missing is replaced).
    pub fn register(&mut self, solver: Box<dyn Solver>) -> Result<(), SolverError> {
        let name = solver.name();
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "_-".contains(c))
        {
            return Err(SolverError::InvalidSetting {
                name: "solver",
                reason: format!(
                    "a backend's name is non-empty ASCII letters, digits, `_` or `-`, got `{name}`"
                ),
            });
        }
        if self.solvers.iter().any(|s| s.name() == name) {
            return Err(SolverError::InvalidSetting {
                name: "solver",
                reason: format!("a backend called `{name}` is already registered"),
            });
        }
        self.missing.retain(|m| m.name != name);
        // a backend that does not stop at the evaluation budget itself is
        // stopped from outside
        let solver: Arc<dyn Solver> = if solver.enforces_budget() {
            Arc::from(solver)
        } else {
            Arc::new(crate::budget::Enforced(Arc::from(solver)))
        };
        self.solvers.push(solver);
        Ok(())
    }

    /// Record a backend that is known by name but cannot be used in this
    /// build (for example a cargo feature that is off), so that asking for
    /// it says why.
    pub fn register_missing(&mut self, name: &'static str, reason: impl Into<String>) {
        if !self.solvers.iter().any(|s| s.name() == name) {
            self.missing.retain(|m| m.name != name);
            self.missing.push(Missing {
                name,
                reason: reason.into(),
            });
        }
    }

    /// The backend called `name`, or an error saying why it is not
    /// available (not compiled in, or unknown: the known names listed).
    pub fn get(&self, name: &str) -> Result<Arc<dyn Solver>, SolverError> {
        if let Some(s) = self.solvers.iter().find(|s| s.name() == name) {
            return Ok(s.clone());
        }
        if let Some(m) = self.missing.iter().find(|m| m.name == name) {
            return Err(SolverError::Unavailable(m.reason.clone()));
        }
        Err(SolverError::Unavailable(format!(
            "unknown solver `{name}` (known: {})",
            self.known().join(", ")
        )))
    }

    /// Names of the usable backends, in registration order.
    pub fn names(&self) -> Vec<&'static str> {
        self.solvers.iter().map(|s| s.name()).collect()
    }

    /// Names of every backend known, usable or not.
    pub fn known(&self) -> Vec<&'static str> {
        let mut v = self.names();
        v.extend(self.missing.iter().map(|m| m.name));
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_names_and_errors() {
        let r = Registry::builtin();
        assert!(r.names().contains(&"sqp") && r.names().contains(&"alm"));
        assert_eq!(r.known().len(), 3);
        let e = r.get("snopt").err().unwrap().to_string();
        assert!(
            e.contains("unknown solver `snopt`") && e.contains("sqp"),
            "{e}"
        );
    }

    #[test]
    fn duplicate_and_bad_names_are_refused() {
        let mut r = Registry::builtin();
        assert!(r.register(Box::new(crate::sqp::Sqp)).is_err());
        let mut e = Registry::empty();
        e.register_missing("sqp", "off");
        assert!(e.get("sqp").err().unwrap().to_string().contains("off"));
        e.register(Box::new(crate::sqp::Sqp)).unwrap();
        assert!(e.get("sqp").is_ok());
    }
}
