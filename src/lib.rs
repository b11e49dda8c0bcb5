//! # ctp — cooperative trajectory planning for several UCAVs
//!
//! The `ctp` command's crate: the figures ([`plot`]) and the benchmark
//! ([`bench`](mod@bench)) on top of the library pipeline [`ctp_pipeline`], whose
//! modules are re-exported here.
//!
//! ```no_run
//! use ctp::pipeline::{solve, SolveOptions};
//! let scenario = ctp::model::scenario::Scenario::load("scenarios/scenario1.json").unwrap();
//! let report = solve(&scenario, &SolveOptions::default()).unwrap();
//! println!("J = {}", report.check.objective);
//! ```

pub use ctp_pipeline::{
    autodiff, compare, error, generate, model, output, pipeline, solvers, suite,
};

pub mod bench;
pub mod bench_expr;
pub mod plot;
pub mod suite_child;

pub use ctp_pipeline::CtpError;

/// The README's and `docs/terms.md`'s Rust examples, compiled and run as
/// doc tests (`cargo test --doc`), so the documents cannot drift from the
/// API.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeExamples;

/// See [`ReadmeExamples`].
#[cfg(doctest)]
#[doc = include_str!("../docs/terms.md")]
pub struct TermsGuideExamples;

/// The backends this build of `ctp` knows by name: the built-in ones
/// ([`solvers::Registry::builtin`]) and the external adapter crates compiled
/// in by cargo features (each also known by name when its feature is off,
/// with the reason it is missing). The CLI, the bench and suites look
/// backends up here.
pub fn registry() -> solvers::Registry {
    solvers::Registry::builtin()
}
