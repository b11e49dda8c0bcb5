//! The NLP of a scenario exported as an AMPL `.nl` file (with `.row` and
//! `.col` name files), for solvers outside ctp: the final-grid NLP the
//! pipeline solves ([`crate::pipeline::final_grid_nlp`]), every term
//! recorded once by the tracing scalar of [`ctp_autodiff::trace`] and
//! written by [`ctp_autodiff::nl::write_nl`]. Bounds, scaling (the NLP's
//! own scaled variables and rows) and the starting point are the ones ctp
//! solves with.

use crate::pipeline::{final_grid_nlp, SolveOptions};
use crate::CtpError;
use ctp_autodiff::nl::{write_nl, NlFiles, NlOptions};
use ctp_autodiff::{Problem, Recorded};
use ctp_model::scenario::Scenario;
use std::path::{Path, PathBuf};

/// An exported NLP: the problem, its recording and the files' text.
pub struct Exported {
    /// The NLP as ctp solves it.
    pub problem: Problem,
    /// Its recording.
    pub recorded: Recorded,
    /// The `.nl`, `.row` and `.col` texts.
    pub files: NlFiles,
}

/// Record and write the final-grid NLP of `scenario` under `opts`. A term
/// that cannot be recorded exactly is an error naming it
/// ([`ctp_autodiff::RecordError`]).
pub fn export_nl(
    scenario: &Scenario,
    opts: &SolveOptions,
    nl: &NlOptions,
    on_stage: &mut dyn FnMut(&str),
) -> Result<Exported, CtpError> {
    let (_, problem) = final_grid_nlp(scenario, opts, on_stage)?;
    let recorded = problem.record()?;
    let files = write_nl(&recorded, nl);
    Ok(Exported {
        problem,
        recorded,
        files,
    })
}

/// The three paths of an export to `out` (`FILE.nl`, `FILE.row`,
/// `FILE.col`; a name without the `.nl` extension gets it).
pub fn export_paths(out: &Path) -> [PathBuf; 3] {
    let stem = if out.extension().is_some_and(|e| e == "nl") {
        out.with_extension("")
    } else {
        out.to_path_buf()
    };
    let with = |ext: &str| {
        let mut s = stem.clone().into_os_string();
        s.push(ext);
        PathBuf::from(s)
    };
    [with(".nl"), with(".row"), with(".col")]
}

/// Write the three files of an export next to each other; returns their
/// paths.
pub fn write_files(files: &NlFiles, out: &Path) -> Result<[PathBuf; 3], CtpError> {
    let paths = export_paths(out);
    for (p, text) in paths.iter().zip([&files.nl, &files.row, &files.col]) {
        std::fs::write(p, text).map_err(|source| CtpError::Io {
            path: p.display().to_string(),
            source,
        })?;
    }
    Ok(paths)
}
