//! The `ctp` binary end to end: bad input gives exit 2 with a message naming
//! the cause; solve -> check round trips; compare is reproducible.

use std::path::PathBuf;
use std::process::{Command, Output};

fn ctp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ctp"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run ctp")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ctp-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_input_error(o: &Output, needle: &str) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(2), "exit code for bad input; stderr: {e}");
    assert!(e.contains(needle), "message should name `{needle}`: {e}");
    assert!(!e.contains("panicked"), "no panic: {e}");
    assert_eq!(e.trim().lines().count(), 1, "one-line error: {e}");
}

#[test]
fn missing_scenario_file() {
    assert_input_error(&ctp(&["solve", "no/such/file.json"]), "no/such/file.json");
}

#[test]
fn malformed_json() {
    let d = tmp("malformed");
    let p = d.join("bad.json");
    std::fs::write(&p, "{\"name\": \"x\",, }").unwrap();
    assert_input_error(&ctp(&["solve", p.to_str().unwrap()]), "line 1");
}

#[test]
fn scenario_failing_validation() {
    let d = tmp("invalid");
    let p = d.join("s.json");
    let s = std::fs::read_to_string("scenarios/scenario1.json").unwrap().replacen("\"target\": \"T1\"", "\"target\": \"T9\"", 1);
    std::fs::write(&p, s).unwrap();
    assert_input_error(&ctp(&["solve", p.to_str().unwrap()]), "T9");
}

#[test]
fn unknown_solver() {
    assert_input_error(&ctp(&["solve", "scenarios/scenario1.json", "--solver", "snopt"]), "snopt");
}

#[cfg(not(feature = "ipopt"))]
#[test]
fn ipopt_not_compiled_in() {
    assert_input_error(&ctp(&["solve", "scenarios/scenario1.json", "--solver", "ipopt"]), "--features ipopt");
}

#[test]
fn bad_usage_is_exit_2() {
    let o = ctp(&["solve"]);
    assert_eq!(o.status.code(), Some(2));
    let o = ctp(&["frobnicate"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn check_rejects_a_solution_of_another_scenario() {
    let d = tmp("mismatch");
    let p = d.join("sol.json");
    std::fs::write(&p, r#"{"scenario": "scenario2", "objective": 1.0, "vehicles": []}"#).unwrap();
    assert_input_error(&ctp(&["check", "scenarios/scenario1.json", p.to_str().unwrap()]), "scenario");
}

#[test]
fn check_fails_on_the_straight_line() {
    // the straight line to the AAR cuts through threats: check must say so (exit 1)
    let d = tmp("straight");
    let p = d.join("sol.json");
    let sc = ctp::model::scenario::Scenario::load("scenarios/scenario1.json").unwrap();
    let p4 = ctp::pipeline::problem4(&sc, &ctp::pipeline::SolveOptions::default()).unwrap();
    let traj = p4.initial_guess();
    let sol = ctp::model::solution::SolutionFile {
        scenario: "scenario1".into(),
        objective: 1.0,
        vehicles: traj
            .iter()
            .map(|t| {
                ctp::model::solution::VehicleSolution::new(
                    t.name.clone(),
                    t.duration,
                    3,
                    t.spline.knots.as_slice().to_vec(),
                    t.spline.control_points.clone(),
                )
            })
            .collect(),
        extra: Default::default(),
    };
    sol.save(&p).unwrap();
    let o = ctp(&["check", "scenarios/scenario1.json", p.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("check fails"), "{}", stderr(&o));
}
