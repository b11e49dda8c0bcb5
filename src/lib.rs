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
    autodiff, compare, error, generate, kkt, model, output, pipeline, quality, replan, replan_cost,
    replan_start, simulate, single, solvers, suite,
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
///
/// | name | adapter crate | cargo feature |
/// |---|---|---|
/// | `open` | `ctp-open` (OpEn: PANOC in an augmented Lagrangian) | `open` |
/// | `slsqp` | `ctp-nlopt` (NLopt's SLSQP) | `slsqp` |
/// | `auglag` | `ctp-nlopt` (NLopt's AUGLAG with L-BFGS) | `auglag` |
pub fn registry() -> solvers::Registry {
    let mut r = solvers::Registry::builtin();
    // The names are fixed and distinct from the built-in ones, so
    // registering cannot fail.
    #[cfg(feature = "open")]
    r.register(Box::new(ctp_open::Open))
        .expect("`open` is registered once");
    #[cfg(not(feature = "open"))]
    r.register_missing(
        "open",
        "solver `open` (OpEn) is not compiled in: rebuild with `--features open`",
    );
    #[cfg(feature = "slsqp")]
    r.register(Box::new(ctp_nlopt::Slsqp))
        .expect("`slsqp` is registered once");
    #[cfg(not(feature = "slsqp"))]
    r.register_missing(
        "slsqp",
        "solver `slsqp` (NLopt's SLSQP) is not compiled in: rebuild with `--features slsqp` \
         (building NLopt needs cmake)",
    );
    #[cfg(feature = "auglag")]
    r.register(Box::new(ctp_nlopt::Auglag))
        .expect("`auglag` is registered once");
    #[cfg(not(feature = "auglag"))]
    r.register_missing(
        "auglag",
        "solver `auglag` (NLopt's AUGLAG) is not compiled in: rebuild with `--features auglag` \
         (building NLopt needs cmake)",
    );
    r
}
