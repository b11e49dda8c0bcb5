//! `ctp suite`: spec errors are exit-2 messages naming the field; a suite
//! run serially and on two jobs gives the same records apart from times;
//! a re-run skips what is done and redoes only missing or torn records.

use ctp::suite::Record;
use std::path::Path;
use std::process::Output;

mod common;
use common::{ctp, text, tmp};

/// 2 tiny generated cases x sqp, alm (no Ipopt: the test runs in every build).
const SPEC: &str = r#"{
  "name": "tiny",
  "backends": ["sqp", "alm"],
  "settings": {"time_limit_s": 30, "max_iter": 200},
  "generated": [{"name": "g", "vehicles": [1, 2], "seeds": 3, "collocation": 10, "control_points": 8}]
}"#;

fn write_spec(dir: &Path, text: &str) -> String {
    let p = dir.join("spec.json");
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

fn records(dir: &Path) -> Vec<Record> {
    std::fs::read_to_string(dir.join("results.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn run(spec: &str, out: &Path, jobs: &str) -> Output {
    let o = ctp(&[
        "suite",
        spec,
        "--out",
        out.to_str().unwrap(),
        "--jobs",
        jobs,
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    o
}

#[test]
fn bad_specs_are_exit_2_naming_the_field() {
    let d = tmp("bad");
    let cases = [
        (
            r#"{"name": "x", "backends": ["sqp"], "generated": [{"name": "g", "vehicles": 2, "seeds": 1, "collocation": 10, "control_point": 8}]}"#,
            "generated[0].control_point: unknown field",
        ),
        (
            r#"{"name": "x", "backends": ["simplex"], "generated": []}"#,
            "backends[0]: ",
        ),
        (
            r#"{"name": "x", "backends": ["sqp"], "settings": {"time_limit_s": "fast"}, "generated": []}"#,
            "settings.time_limit_s: expected a number, got a string",
        ),
    ];
    for (spec, want) in cases {
        let p = write_spec(&d, spec);
        let o = ctp(&["suite", &p, "--out", d.join("out").to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.starts_with(&format!("ctp: error: suite spec {p}: ")) && err.contains(want),
            "{err} (want {want})"
        );
    }
    let o = ctp(&[
        "suite",
        d.join("missing.json").to_str().unwrap(),
        "--out",
        "x",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.json"));
}

#[test]
fn serial_and_parallel_agree_and_reruns_resume() {
    let d = tmp("runs");
    let spec = write_spec(&d, SPEC);
    let (a, b) = (d.join("serial"), d.join("parallel"));
    run(&spec, &a, "1");
    run(&spec, &b, "2");
    let (ra, rb) = (records(&a), records(&b));
    assert_eq!(ra.len(), 4);
    let ids: Vec<(String, String)> = ra
        .iter()
        .map(|r| (r.case.clone(), r.backend.clone()))
        .collect();
    assert_eq!(
        ids,
        [
            ("g/n1-s3-nc10-m8", "sqp"),
            ("g/n1-s3-nc10-m8", "alm"),
            ("g/n2-s3-nc10-m8", "sqp"),
            ("g/n2-s3-nc10-m8", "alm")
        ]
        .map(|(c, b)| (c.to_string(), b.to_string()))
    );
    for (x, y) in ra.iter().zip(&rb) {
        assert_eq!(x.without_times(), y.without_times());
        assert!(x.solve_time_s > 0.0);
        assert!(x.solved, "{x:?}");
        assert!(x.objective.is_some() && x.iterations > 0 && x.stages > 0);
    }
    assert_eq!(ra[0].build.ctp_version, env!("CARGO_PKG_VERSION"));
    // reports: the same tables apart from times
    let ja: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("report.json")).unwrap()).unwrap();
    assert_eq!(ja["cases"], 2);
    assert_eq!(ja["backend_rows"][0]["solved"], 2);
    for f in ["report.md", "profile-time.svg", "profile-iterations.svg"] {
        assert!(a.join(f).exists(), "{f}");
    }

    // a re-run does nothing: the file is unchanged, times included
    let before = std::fs::read_to_string(a.join("results.jsonl")).unwrap();
    let o = run(&spec, &a, "2");
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("4 already in"),
        "{}",
        text(&o)
    );
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("0 to run"),
        "{}",
        text(&o)
    );
    assert_eq!(
        std::fs::read_to_string(a.join("results.jsonl")).unwrap(),
        before
    );

    // an interrupted run: one record lost, the next one torn mid-line
    let lines: Vec<&str> = before.lines().collect();
    let torn = format!("{}\n{}\n{}", lines[0], lines[3], &lines[2][..40]);
    std::fs::write(a.join("results.jsonl"), torn).unwrap();
    let o = run(&spec, &a, "1");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("2 already in") && err.contains("2 to run"),
        "{err}"
    );
    let rc = records(&a);
    assert_eq!(rc.len(), 4);
    // kept records are untouched (same times), redone ones agree apart from times
    assert_eq!(rc[0], ra[0]);
    assert_eq!(rc[3], ra[3]);
    assert_eq!(rc[1].without_times(), ra[1].without_times());
    assert_eq!(rc[2].without_times(), ra[2].without_times());

    // other settings are other runs: an edit of the spec (max_iter 200 ->
    // 199) matches no record; --report-only keeps every one (set aside in
    // results-other.jsonl) and exits 1
    let changed = SPEC.replace("\"max_iter\": 200", "\"max_iter\": 199");
    let spec2 = write_spec(&d, &changed);
    let before = std::fs::read_to_string(a.join("results.jsonl")).unwrap();
    let o = ctp(&[
        "suite",
        &spec2,
        "--out",
        a.to_str().unwrap(),
        "--report-only",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("4 record(s) of other runs or settings set aside")
            && err.contains("no record"),
        "{err}"
    );
    assert!(records_or_empty(&a).is_empty());
    let other = std::fs::read_to_string(a.join("results-other.jsonl")).unwrap();
    assert_eq!(other, before, "every record kept, unchanged");
    let md = std::fs::read_to_string(a.join("report.md")).unwrap();
    assert!(
        md.contains("0 recorded") && md.contains("missing: 2"),
        "{md}"
    );
    // the spec as it was: the records come back, exit 0
    let spec1 = write_spec(&d, SPEC);
    let o = ctp(&[
        "suite",
        &spec1,
        "--out",
        a.to_str().unwrap(),
        "--report-only",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert_eq!(
        std::fs::read_to_string(a.join("results.jsonl")).unwrap(),
        before
    );
    assert_eq!(
        std::fs::read_to_string(a.join("results-other.jsonl")).unwrap(),
        ""
    );
}

#[test]
fn torn_lines_are_kept_apart_not_deleted() {
    let d = tmp("torn");
    let spec = write_spec(&d, SPEC);
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(
        out.join("results.jsonl"),
        "{\"case\": \"g/n1-s3-nc10-m8\", \"torn",
    )
    .unwrap();
    let o = ctp(&[
        "suite",
        &spec,
        "--out",
        out.to_str().unwrap(),
        "--report-only",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert_eq!(
        std::fs::read_to_string(out.join("results-unparsable.txt")).unwrap(),
        "{\"case\": \"g/n1-s3-nc10-m8\", \"torn\n"
    );
}

#[test]
fn fail_on_error_exits_1_when_a_run_fails() {
    let d = tmp("fail");
    // 501 control points exceed the model's limit: the run is an error
    let spec = write_spec(
        &d,
        r#"{"name": "f", "backends": ["sqp"],
            "generated": [{"name": "g", "vehicles": 1, "seeds": 1, "collocation": 10, "control_points": 501}]}"#,
    );
    let out = d.join("out");
    let o = ctp(&[
        "suite",
        &spec,
        "--out",
        out.to_str().unwrap(),
        "--jobs",
        "1",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert_eq!(records(&out)[0].status, "error");
    let o = ctp(&[
        "suite",
        &spec,
        "--out",
        out.to_str().unwrap(),
        "--fail-on-error",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr)
            .contains("1 run(s) failed: g/n1-s1-nc10-m501 / sqp: error"),
        "{}",
        text(&o)
    );
}

/// An interrupted suite leaves no temporary file, and resumes.
#[test]
fn an_interrupted_suite_leaves_no_temporary_files() {
    let d = tmp("interrupt");
    let spec = write_spec(&d, SPEC);
    let out = d.join("out");
    let tmpdir = d.join("tmpdir");
    std::fs::create_dir_all(&tmpdir).unwrap();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_ctp"))
        .args([
            "suite",
            &spec,
            "--out",
            out.to_str().unwrap(),
            "--jobs",
            "1",
        ])
        .env("TMPDIR", &tmpdir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // interrupt after the first record (or after 20 s at most)
    let t0 = std::time::Instant::now();
    while records_or_empty(&out).is_empty() && t0.elapsed().as_secs() < 20 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let pid = child.id();
    let k = std::process::Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status()
        .unwrap();
    assert!(k.success());
    let _ = child.wait();
    let left: Vec<_> = std::fs::read_dir(&tmpdir).unwrap().collect();
    assert!(left.is_empty(), "{left:?}");
    assert!(!std::env::temp_dir()
        .join(format!("ctp-suite-{pid}"))
        .exists());
    // a re-run completes what is missing
    run(&spec, &out, "1");
    assert_eq!(records(&out).len(), 4);
}

fn records_or_empty(dir: &Path) -> Vec<Record> {
    let t = std::fs::read_to_string(dir.join("results.jsonl")).unwrap_or_default();
    t.lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// A backend from another crate: delegates to the SQP under its own name
/// and counts its solves.
struct Counted {
    calls: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

impl ctp::solvers::Solver for Counted {
    fn name(&self) -> &'static str {
        "counted"
    }
    fn solve(
        &self,
        nlp: &dyn ctp::autodiff::Nlp,
        settings: &ctp::solvers::Settings,
        warm: Option<&ctp::solvers::WarmStart>,
    ) -> Result<ctp::solvers::Outcome, ctp::solvers::SolverError> {
        self.calls.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        let mut out = ctp::solvers::sqp::Sqp.solve(nlp, settings, warm)?;
        out.solver = "counted".into();
        Ok(out)
    }
}

#[test]
fn a_registered_backend_runs_through_pipeline_compare_and_suites() {
    use std::sync::atomic::Ordering::SeqCst;
    let calls = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let mut reg = ctp::solvers::Registry::builtin();
    reg.register(Box::new(Counted {
        calls: calls.clone(),
    }))
    .unwrap();
    let sc = ctp::generate::generate(1, 3).unwrap();
    let opts = ctp::pipeline::SolveOptions {
        solver: "counted".into(),
        collocation: Some(10),
        control_points: Some(8),
        registry: reg.clone(),
        ..Default::default()
    };
    // the pipeline: every stage through the registered backend
    let r = ctp::pipeline::solve(&sc, &opts).unwrap();
    assert!(r.success(), "{}", r.verdict());
    assert_eq!(calls.load(SeqCst), r.stages.len());
    let sqp = ctp::pipeline::solve(
        &sc,
        &ctp::pipeline::SolveOptions {
            solver: "sqp".into(),
            ..opts.clone()
        },
    )
    .unwrap();
    assert_eq!(r.trajectories, sqp.trajectories);

    // compare: the same verdicts, both modes
    for mode in [ctp::quality::Mode::Pipeline, ctp::quality::Mode::SingleNlp] {
        let before = calls.load(SeqCst);
        let cs = ctp::compare::CompareSettings {
            mode,
            ..Default::default()
        };
        let rep = ctp::compare::compare_formulations(
            std::slice::from_ref(&sc),
            &[ctp::pipeline::Formulation::Flat],
            &["sqp".into(), "counted".into()],
            &cs,
            &opts,
            &mut |_| {},
        )
        .unwrap();
        assert!(calls.load(SeqCst) > before);
        assert_eq!(rep.rows[1].solver, "counted");
        assert_eq!(rep.rows[0].objective, rep.rows[1].objective);
        assert_eq!(rep.rows[0].verdict, rep.rows[1].verdict);
        assert_eq!(rep.rows[1].objective_gap, Some(0.0));
    }

    // a suite, in-process: the spec knows the backend through the registry
    let spec_text = r#"{"name": "reg", "backends": ["sqp", "counted"],
        "generated": [{"name": "g", "vehicles": 1, "seeds": 3, "collocation": 10, "control_points": 8}]}"#;
    let e = ctp::suite::Spec::parse(
        spec_text,
        "reg.json",
        Path::new("."),
        &ctp::solvers::Registry::builtin(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("backends[1]: unknown solver `counted`"), "{e}");
    let spec = ctp::suite::Spec::parse(spec_text, "reg.json", Path::new("."), &reg).unwrap();
    let d = tmp("registry");
    let before = calls.load(SeqCst);
    ctp::suite::run_parallel(
        &spec,
        &d.join(ctp::suite::RESULTS_FILE),
        1,
        &|run| ctp::suite::run_one(run, &reg),
        &mut |_, _, _| {},
    )
    .unwrap();
    assert!(calls.load(SeqCst) > before);
    let fin = ctp::suite::finish(&spec, &d).unwrap();
    let row = &fin.report.case_rows[0];
    assert_eq!(row.verdicts, ["solved", "solved"]);
    let (a, b) = (
        row.results[0].as_ref().unwrap(),
        row.results[1].as_ref().unwrap(),
    );
    assert_eq!(a.objective, b.objective);
    assert!(b.evaluations[0] > 0 && b.evaluations == a.evaluations);
}

/// The single-NLP mode in a suite, with repeats: every backend gets the
/// same NLP, the record has the NLP's verdict and every repeat's time.
#[test]
fn single_nlp_suite_with_repeats() {
    let d = tmp("single");
    let spec = write_spec(
        &d,
        r#"{"name": "one-nlp", "backends": ["sqp", "alm"],
            "settings": {"time_limit_s": 30, "mode": "single_nlp", "repeats": 2},
            "generated": [{"name": "g", "vehicles": 2, "seeds": 3, "collocation": 10, "control_points": 8}]}"#,
    );
    let out = d.join("out");
    run(&spec, &out, "2");
    let rs = records(&out);
    assert_eq!(rs.len(), 2);
    let fp = &rs[0].nlp.as_ref().unwrap().fingerprint;
    for r in &rs {
        let v = r.nlp.as_ref().expect("the NLP's verdict");
        assert_eq!(&v.fingerprint, fp);
        assert_eq!(r.times_s.len(), 2);
        assert_eq!(r.stages, 1);
        assert_eq!(r.solved, v.status == ctp::solvers::Status::Converged);
        assert!(r.evaluations.iter().all(|&e| e > 0), "{r:?}");
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("Mode: single NLP") && md.contains("KKT residual"),
        "{md}"
    );
}

/// `suites/backends.json` (the backend comparison) reads with every
/// backend compiled in: six backends, equal time and evaluation budgets.
#[cfg(all(
    feature = "ipopt",
    feature = "open",
    feature = "slsqp",
    feature = "auglag"
))]
#[test]
fn the_backend_comparison_spec_reads() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/suites/backends.json");
    let spec = ctp::suite::Spec::load(path, &ctp::registry()).unwrap();
    assert_eq!(
        spec.backends,
        ["sqp", "ipopt", "alm", "open", "slsqp", "auglag"]
    );
    let first = &spec.runs[0].settings;
    assert!(!first.budget.is_unlimited());
    for r in &spec.runs {
        assert_eq!(r.settings.budget, first.budget);
        assert_eq!(r.settings.time_limit_s, first.time_limit_s);
    }
}
