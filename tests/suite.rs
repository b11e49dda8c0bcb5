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

    // other settings are other runs: nothing of the old file counts
    let changed = SPEC.replace("\"max_iter\": 200", "\"max_iter\": 150");
    let spec2 = write_spec(&d, &changed);
    let o = ctp(&[
        "suite",
        &spec2,
        "--out",
        a.to_str().unwrap(),
        "--report-only",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("4 record(s) of other runs"));
    assert!(records_or_empty(&a).is_empty());
    let md = std::fs::read_to_string(a.join("report.md")).unwrap();
    assert!(
        md.contains("0 recorded") && md.contains("missing: 2"),
        "{md}"
    );
}

fn records_or_empty(dir: &Path) -> Vec<Record> {
    let t = std::fs::read_to_string(dir.join("results.jsonl")).unwrap_or_default();
    t.lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}
