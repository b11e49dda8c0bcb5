//! `ctp suite`: a benchmark suite ([`ctp::suite`], docs/suites.md), each run
//! in a child process of this binary, and its reports.

use super::Fail;
use ctp::plot::html::write_report_page;
use ctp::CtpError;

/// The options of `ctp suite`.
#[derive(clap::Args)]
pub struct SuiteArgs {
    /// Suite spec (JSON; see docs/suites.md).
    #[arg(required_unless_present = "run_json")]
    spec: Option<String>,
    /// Output directory (results.jsonl, reports, profiles).
    #[arg(long, required_unless_present = "run_json")]
    out: Option<String>,
    /// Runs at a time, each in its own single-threaded process
    /// (default: the available cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Run nothing: rewrite the reports from DIR/results.jsonl (records
    /// of other settings are set aside in DIR/results-other.jsonl, never
    /// deleted; exit 1 when no record matches the spec).
    #[arg(long = "report-only")]
    report_only: bool,
    /// Exit 1 when a run failed (an error, a panic, a crashed or killed
    /// child process), for CI.
    #[arg(long = "fail-on-error")]
    fail_on_error: bool,
    /// Internal: solve one run (JSON) in this process and print its record.
    #[arg(long = "run-json", hide = true)]
    run_json: Option<String>,
}

/// `ctp suite`.
pub fn run(a: SuiteArgs) -> Result<(), Fail> {
    let SuiteArgs {
        spec,
        out,
        jobs,
        report_only,
        fail_on_error,
        run_json,
    } = a;
    let registry = ctp::registry();
    if let Some(json) = run_json {
        let run: ctp::suite::Run =
            serde_json::from_str(&json).map_err(|e| CtpError::Usage(format!("--run-json: {e}")))?;
        println!("{}", ctp::suite::run_one(&run, &registry).to_line());
        return Ok(());
    }
    let (spec_path, out) = (spec.expect("clap"), out.expect("clap"));
    let spec = ctp::suite::Spec::load(&spec_path, &registry)?;
    let dir = std::path::PathBuf::from(&out);
    if !report_only {
        run_suite(&spec, &dir, jobs)?;
    }
    finish_suite(&spec, &dir, fail_on_error)
}

/// `ctp suite` without `--report-only`: every pending run in a child
/// process of this binary.
fn run_suite(
    spec: &ctp::suite::Spec,
    dir: &std::path::Path,
    jobs: Option<usize>,
) -> Result<(), Fail> {
    let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        return Err(Fail::Input(CtpError::Usage(
            "--jobs must be at least 1".into(),
        )));
    }
    let exe = ctp::suite_child::child_exe();
    let results = dir.join(ctp::suite::RESULTS_FILE);
    let done = ctp::suite::load_dir(dir)?;
    let todo = ctp::suite::pending(spec, &done).len();
    eprintln!(
        "== suite {}: {} runs, {} already in {}, {todo} to run on {jobs} job(s)",
        spec.name,
        spec.runs.len(),
        spec.runs.len() - todo,
        dir.display()
    );
    ctp::suite::run_parallel(
        spec,
        &results,
        jobs,
        &|run| ctp::suite_child::run_in_child(&exe, run),
        &mut |k, n, r| {
            eprintln!(
                "== [{k}/{n}] {} / {}: {}{}, {} iterations, {:.2} s",
                r.case,
                r.backend,
                r.status,
                match r.check_holds {
                    Some(false) => ", check fails",
                    _ => "",
                },
                r.iterations,
                r.solve_time_s
            )
        },
    )?;
    Ok(())
}

/// The reports of a suite; exit 1 when no record matches the spec, or with
/// `--fail-on-error` when a run failed.
fn finish_suite(
    spec: &ctp::suite::Spec,
    dir: &std::path::Path,
    fail_on_error: bool,
) -> Result<(), Fail> {
    let fin = ctp::suite::finish(spec, dir)?;
    if fin.set_aside > 0 || fin.restored > 0 || fin.unparsable > 0 {
        eprintln!(
            "== {} record(s) of other runs or settings set aside in {}, {} taken back from it, {} unparsable line(s) moved to {} ({} record(s) set aside in all)",
            fin.set_aside,
            ctp::suite::OTHER_FILE,
            fin.restored,
            fin.unparsable,
            ctp::suite::UNPARSABLE_FILE,
            fin.other
        );
    }
    print!("{}", fin.report.backend_table());
    for f in &fin.files {
        println!("{}", f.display());
    }
    // one page of the report: its markdown and profiles
    let page = dir.join("report.html");
    let svgs: Vec<_> = fin
        .files
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "svg"))
        .cloned()
        .collect();
    write_report_page(
        &page,
        &format!("ctp suite {}", spec.name),
        &fin.report.markdown(),
        &svgs,
    )?;
    println!("{}", page.display());
    if fin.report.recorded == 0 {
        return Err(Fail::NotSolved(format!(
            "suite {}: no record in {} matches the spec's runs ({} record(s) of other runs or settings kept in {})",
            spec.name,
            dir.join(ctp::suite::RESULTS_FILE).display(),
            fin.other,
            ctp::suite::OTHER_FILE
        )));
    }
    let failed: Vec<String> = fin
        .report
        .case_rows
        .iter()
        .flat_map(|r| r.results.iter().flatten())
        .filter(|r| r.run_failed())
        .map(|r| format!("{} / {}: {}", r.case, r.backend, r.status))
        .collect();
    if fail_on_error && !failed.is_empty() {
        return Err(Fail::NotSolved(format!(
            "suite {}: {} run(s) failed: {}",
            spec.name,
            failed.len(),
            failed.join(", ")
        )));
    }
    Ok(())
}
