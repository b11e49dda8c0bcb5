//! `ctp.suite`: benchmark suites from Python (the same runs, records and
//! reports as `ctp suite`, from `ctp_pipeline::suite`). The Python side,
//! `suite.py` next to this file, is compiled into the extension and
//! registered as the submodule `ctp.suite` (importable, so Dask pickles its
//! task function by reference); the functions below are its `_plan`,
//! `_run`, `_failed`, `_append` and `_finish`.

use crate::py::{py_err, registry};
use ctp_pipeline::suite::{self, Record, Run, Spec};
use ctp_pipeline::CtpError as RsError;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::path::PathBuf;

const SOURCE: &str = include_str!("suite.py");

/// The pending runs of a spec (JSON texts, in suite order), the number of
/// runs, and the results file `out/results.jsonl`.
#[pyfunction]
#[pyo3(name = "_plan")]
fn plan(spec: PathBuf, out: PathBuf) -> PyResult<(Vec<String>, usize, String)> {
    let spec = Spec::load(&spec, &registry()).map_err(py_err)?;
    let results = out.join(suite::RESULTS_FILE);
    std::fs::create_dir_all(&out).map_err(|source| {
        py_err(RsError::Io {
            path: out.display().to_string(),
            source,
        })
    })?;
    let records = suite::load_dir(&out).map_err(py_err)?;
    let todo = suite::pending(&spec, &records)
        .into_iter()
        .map(|r| serde_json::to_string(r).expect("runs serialize"))
        .collect();
    Ok((todo, spec.runs.len(), results.display().to_string()))
}

/// Solve one run (JSON) in this process with the GIL released; its record
/// as a JSON line. Ipopt is not thread-safe: one run per process at a time.
#[pyfunction]
#[pyo3(name = "_run")]
fn run(py: Python<'_>, run: &str) -> PyResult<String> {
    let run: Run = serde_json::from_str(run)
        .map_err(|e| PyValueError::new_err(format!("not a suite run: {e}")))?;
    let reg = registry();
    Ok(py.detach(|| suite::run_one(&run, &reg).to_line()))
}

/// The record of a run that gave no result (e.g. its Dask task failed):
/// `status` (`crashed`) and `message`, as `ctp suite` records a dead child.
#[pyfunction]
#[pyo3(name = "_failed")]
fn failed(run: &str, status: &str, message: &str) -> PyResult<String> {
    let run: Run = serde_json::from_str(run)
        .map_err(|e| PyValueError::new_err(format!("not a suite run: {e}")))?;
    Ok(Record::failed(&run, status, message).to_line())
}

/// Append a record (JSON line) to a results file.
#[pyfunction]
#[pyo3(name = "_append")]
fn append(results: PathBuf, record: &str) -> PyResult<()> {
    let rec: Record = serde_json::from_str(record)
        .map_err(|e| PyValueError::new_err(format!("not a suite record: {e}")))?;
    suite::append_record(&results, &rec).map_err(py_err)
}

/// Rewrite `out/results.jsonl` in suite order and write the reports; the
/// report (JSON text), records set aside now in `results-other.jsonl`,
/// unparsable lines moved to `results-unparsable.txt`.
#[pyfunction]
#[pyo3(name = "_finish")]
fn finish(py: Python<'_>, spec: PathBuf, out: PathBuf) -> PyResult<(String, usize, usize)> {
    let spec = Spec::load(&spec, &registry()).map_err(py_err)?;
    let fin = py.detach(|| suite::finish(&spec, &out)).map_err(py_err)?;
    Ok((
        serde_json::to_string(&fin.report).expect("reports serialize"),
        fin.set_aside,
        fin.unparsable,
    ))
}

/// Create `ctp.suite` (also in `sys.modules`) and attach it to `m`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let code = std::ffi::CString::new(SOURCE).expect("no NUL in suite.py");
    let sub = PyModule::from_code(py, &code, c"ctp/suite.py", c"ctp.suite")?;
    sub.add_function(wrap_pyfunction!(plan, &sub)?)?;
    sub.add_function(wrap_pyfunction!(run, &sub)?)?;
    sub.add_function(wrap_pyfunction!(append, &sub)?)?;
    sub.add_function(wrap_pyfunction!(failed, &sub)?)?;
    sub.add_function(wrap_pyfunction!(finish, &sub)?)?;
    m.add("suite", &sub)?;
    Ok(())
}
