//! Benchmark suites: many scenarios x several backends, one JSON Lines file
//! of results, Dolan-Moré performance profiles and CUTEst-style tables
//! (the spec reference is docs/suites.md).
//!
//! * [`Spec::load`] reads a suite spec (JSON) and expands it into [`Run`]s,
//!   one per (case, backend), in a stable order: generated families in file
//!   order (vehicles, seeds, N_c, m nested in that order), then the scenario
//!   files, the backends innermost in the spec's order. Backends are looked
//!   up in a [`ctp_solvers::Registry`], so a caller's own backend runs in a
//!   suite like the built-in ones.
//! * [`run_one`] solves one run in this process and gives its [`Record`];
//!   the `ctp suite` command runs it in a child process per run (the `ctp`
//!   binary, which knows the backends of `ctp::registry()`), the Python
//!   module `ctp.suite` in a Dask task; a library user with a registry of
//!   their own runs [`run_parallel`] with `|run| run_one(run, &registry)`.
//! * [`run_parallel`] runs the runs not yet recorded on N worker threads
//!   through a caller-given executor, appending each record to the file as
//!   soon as it is done (so an interrupted suite resumes: a re-run skips the
//!   runs whose record is there with the same fingerprint).
//! * [`finish`] rewrites the results file in the spec's order, sets the
//!   records of other runs aside (never deletes them) and writes the reports
//!   ([`Report`]: markdown, JSON, two SVG performance profiles) under the
//!   quality rule of [`crate::quality`].
//!
//! Records are deterministic apart from the time fields (`solve_time_s`,
//! `times_s`): no timestamps, no host names, and a run's result does not
//! depend on where or in which order it ran (runs that stop at the time
//! limit excepted).

pub mod montecarlo;
mod record;
mod report;
mod spec;
mod svg;

pub use record::{
    append_record, finish, load_dir, load_records, load_records_and_rest, pending, run_one,
    run_parallel, select, BuildInfo, Finished, Record, RunSummary, OTHER_FILE, RESULTS_FILE,
    UNPARSABLE_FILE,
};
pub use report::{
    performance_profile, rho, shifted_geometric_mean, BackendRow, CaseRow, Curve, Profile, Report,
};
pub use spec::{
    scenario_hash, EvalBudget, ReportSettings, Run, RunSettings, Source, Spec, SGM_SHIFT_S,
};
pub use svg::profile_svg;

#[cfg(test)]
mod tests;
