//! The `ctp` binary end to end: bad input gives exit 2 with a message naming
//! the cause; solve -> check round trips; compare is reproducible.

use std::process::Output;

mod common;
use common::{ctp, tmp};

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_input_error(o: &Output, needle: &str) {
    let e = stderr(o);
    assert_eq!(
        o.status.code(),
        Some(2),
        "exit code for bad input; stderr: {e}"
    );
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
    let s = std::fs::read_to_string("scenarios/scenario1.json")
        .unwrap()
        .replacen("\"target\": \"T1\"", "\"target\": \"T9\"", 1);
    std::fs::write(&p, s).unwrap();
    assert_input_error(&ctp(&["solve", p.to_str().unwrap()]), "T9");
}

#[test]
fn unknown_solver() {
    assert_input_error(
        &ctp(&["solve", "scenarios/scenario1.json", "--solver", "snopt"]),
        "snopt",
    );
}

#[cfg(not(feature = "ipopt"))]
#[test]
fn ipopt_not_compiled_in() {
    assert_input_error(
        &ctp(&["solve", "scenarios/scenario1.json", "--solver", "ipopt"]),
        "--features ipopt",
    );
}

#[test]
fn backend_options_are_passed_and_checked() {
    assert_input_error(
        &ctp(&["solve", "scenarios/scenario1.json", "--option", "qp"]),
        "KEY=VALUE",
    );
    assert_input_error(
        &ctp(&[
            "solve",
            "scenarios/scenario1.json",
            "--option",
            "qp=qpoases",
        ]),
        "qp",
    );
    // the elastic clarabel QPs alone solve a small grid too
    let o = ctp(&[
        "solve",
        "scenarios/scenario1.json",
        "--collocation",
        "10",
        "--control-points",
        "8",
        "--no-multiresolution",
        "--no-refine",
        "--quiet",
        "--option",
        "qp=clarabel",
    ]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("status"), "{text}");
    assert!(text.contains("converged"), "{text}");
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
    std::fs::write(
        &p,
        r#"{"scenario": "scenario2", "objective": 1.0, "vehicles": []}"#,
    )
    .unwrap();
    assert_input_error(
        &ctp(&["check", "scenarios/scenario1.json", p.to_str().unwrap()]),
        "scenario",
    );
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

#[test]
fn solve_then_check_round_trip_on_both_scenarios() {
    for name in ["scenario1", "scenario2"] {
        let d = tmp(&format!("roundtrip-{name}"));
        let sol = d.join("sol.json");
        let plots = d.join("plots");
        let scen = format!("scenarios/{name}.json");
        let o = ctp(&[
            "solve",
            &scen,
            "--quiet",
            "--out",
            sol.to_str().unwrap(),
            "--plots",
            plots.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(0), "{name}: {}", stderr(&o));
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(out.contains("fine-grid check holds"), "{out}");
        let o = ctp(&["check", &scen, sol.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(0), "{name}: {}", stderr(&o));
        assert!(String::from_utf8_lossy(&o.stdout).contains("check holds"));
        // the figures are written and show the trajectories and obstacles
        let top = std::fs::read_to_string(plots.join("top_view.svg")).unwrap();
        assert!(top.len() > 10_000);
        for needle in ["UCAV1", "UCAV2", "TH1", "NF3", "RD2", "<polyline"] {
            assert!(top.contains(needle), "{name}: top view lacks {needle}");
        }
        for f in [
            "altitude.svg",
            "states.svg",
            "controls.svg",
            "separation.svg",
            "convergence.svg",
        ] {
            let s = std::fs::read_to_string(plots.join(f)).unwrap();
            assert!(
                s.len() > 5_000 && s.contains("<polyline"),
                "{name}: {f} is trivial"
            );
        }
        // `ctp plot` from the file gives the same top view
        let again = d.join("again");
        let o = ctp(&[
            "plot",
            &scen,
            sol.to_str().unwrap(),
            "--out",
            again.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        assert_eq!(
            std::fs::read_to_string(again.join("top_view.svg")).unwrap(),
            top
        );
    }
}

#[test]
fn compare_is_identical_apart_from_times() {
    let d = tmp("compare");
    let run = |tag: &str| {
        let rep = d.join(tag);
        let o = ctp(&[
            "compare",
            "scenarios/scenario1.json",
            "--solvers",
            "sqp",
            "--collocation",
            "25",
            "--no-multiresolution",
            "--repeat",
            "2",
            "--out",
            rep.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(rep.with_extension("json")).unwrap())
                .unwrap();
        for r in v["rows"].as_array_mut().unwrap() {
            let r = r.as_object_mut().unwrap();
            assert!(r.remove("median_time_s").is_some());
            assert!(r.remove("times_s").is_some());
        }
        v
    };
    let a = run("a");
    let b = run("b");
    assert_eq!(a, b);
    assert_eq!(a["rows"][0]["status"], "converged");
}

/// `ctp solve` of scenario 1 on 25 intervals, the solution written to `sol`.
fn solve_scenario1_nc25(sol: &std::path::Path) -> std::process::Output {
    ctp(&[
        "solve",
        "scenarios/scenario1.json",
        "--collocation",
        "25",
        "--quiet",
        "--out",
        sol.to_str().unwrap(),
    ])
}

#[test]
fn check_uses_the_grid_the_solution_was_solved_on() {
    let d = tmp("grid");
    // --out creates missing directories
    let sol = d.join("not").join("yet").join("sol.json");
    let o = solve_scenario1_nc25(&sol);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let solved = String::from_utf8_lossy(&o.stdout).into_owned();
    let o = ctp(&["check", "scenarios/scenario1.json", sol.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // the recomputed objective is the one the solve reported
    let j = |s: &str| {
        s.lines()
            .find(|l| l.starts_with("objective J"))
            .and_then(|l| l.split_whitespace().last().map(str::to_string))
            .unwrap()
    };
    assert_eq!(j(&solved), j(&String::from_utf8_lossy(&o.stdout)));
    // on the scenario's grid (N_c = 100) the trapezoid and the fine grid differ
    let o = ctp(&[
        "check",
        "scenarios/scenario1.json",
        sol.to_str().unwrap(),
        "--collocation",
        "100",
        "--json",
    ]);
    let rep: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(rep["collocation_intervals"], 100);
}

#[test]
fn negative_separation_margin_is_bad_usage() {
    assert_input_error(
        &ctp(&[
            "solve",
            "scenarios/scenario1.json",
            "--separation-margin=-5",
        ]),
        "separation-margin",
    );
}

#[test]
fn every_collision_row_on_request() {
    // with every collision row the NLP is the CasADi peer's: 3162 rows on scenario 1 at N_c = 100
    let sc = ctp::model::scenario::Scenario::load("scenarios/scenario1.json").unwrap();
    let all = ctp::pipeline::SolveOptions {
        separation_margin: f64::INFINITY,
        ..Default::default()
    };
    let p4 = ctp::pipeline::problem4(&sc, &all).unwrap();
    let nlp = p4.build(&p4.initial_guess()).unwrap();
    assert_eq!(ctp::autodiff::Nlp::num_cons(&nlp), 3162);
    let screened = ctp::pipeline::problem4(&sc, &Default::default()).unwrap();
    let nlp = screened.build(&screened.initial_guess()).unwrap();
    assert!(ctp::autodiff::Nlp::num_cons(&nlp) < 3162);
}

#[test]
fn compare_single_nlp_gives_every_backend_the_same_nlp() {
    let d = tmp("single");
    let rep = d.join("rep");
    let o = ctp(&[
        "compare",
        "scenarios/scenario1.json",
        "--solvers",
        "sqp,alm",
        "--collocation",
        "25",
        "--single-nlp",
        "--out",
        rep.to_str().unwrap(),
    ]);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rep.with_extension("json")).unwrap())
            .unwrap();
    assert_eq!(v["mode"], "single_nlp");
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    let fp = &rows[0]["nlp"]["fingerprint"];
    assert!(fp.as_str().unwrap().starts_with("sha256:"));
    for r in rows {
        assert_eq!(&r["nlp"]["fingerprint"], fp, "{r}");
        assert_eq!(r["variables"], rows[0]["variables"]);
        assert_eq!(r["constraints"], rows[0]["constraints"]);
        // the NLP's own verdict decides, the check is reported apart
        assert_eq!(r["status"], r["nlp"]["status"]);
        assert!(r["nlp"]["kkt_residual"].is_number());
    }
    let all_solved = rows.iter().all(|r| r["verdict"] == "solved");
    assert_eq!(
        o.status.code(),
        Some(if all_solved { 0 } else { 1 }),
        "{}",
        stderr(&o)
    );
    let md = std::fs::read_to_string(rep.with_extension("md")).unwrap();
    assert!(md.contains("(the same for every backend)"), "{md}");
}

#[test]
fn check_reports_the_kkt_residual_with_the_files_multipliers() {
    let d = tmp("kkt");
    let sol = d.join("sol.json");
    let o = solve_scenario1_nc25(&sol);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let line = |o: &std::process::Output| {
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .find(|l| l.starts_with("optimality"))
            .unwrap_or_default()
            .to_string()
    };
    // the converged solve: its multipliers make the final NLP stationary
    let o = ctp(&["check", "scenarios/scenario1.json", sol.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let l = line(&o);
    assert!(l.contains("KKT residual") && l.ends_with(": holds"), "{l}");
    let o = ctp(&[
        "check",
        "scenarios/scenario1.json",
        sol.to_str().unwrap(),
        "--json",
    ]);
    let rep: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let r = rep["optimality"]["checked"]["residual"].as_f64().unwrap();
    assert!(r <= rep["optimality"]["checked"]["tolerance"].as_f64().unwrap());
    // the same trajectories with half the multipliers: feasible, not
    // stationary -> the check fails (exit 1) and says why
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&sol).unwrap()).unwrap();
    for row in v["multipliers"]["rows"].as_array_mut().unwrap() {
        row[1] = (0.5 * row[1].as_f64().unwrap()).into();
    }
    let half = d.join("half.json");
    std::fs::write(&half, serde_json::to_string(&v).unwrap()).unwrap();
    let o = ctp(&["check", "scenarios/scenario1.json", half.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(line(&o).contains("does not hold"), "{}", line(&o));
    assert!(stderr(&o).contains("optimality"), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("feasibility                      holds"));
    // without multipliers: said, not judged
    v.as_object_mut().unwrap().remove("multipliers");
    let none = d.join("none.json");
    std::fs::write(&none, serde_json::to_string(&v).unwrap()).unwrap();
    let o = ctp(&["check", "scenarios/scenario1.json", none.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        line(&o).contains("not checked: the solution file carries no multipliers"),
        "{}",
        line(&o)
    );
}

#[test]
fn the_alms_inner_iterations_count_against_max_iter() {
    // One NLP solve (no coarse grids, no refinement) of scenario 1 from its
    // straight-line start needs more than 15 inner iterations: at
    // `--max-iter 15` the ALM stops at the iteration limit, its stage's
    // counter `inner_iterations` at 15.
    let d = tmp("alm-max-iter");
    let out = d.join("s.json");
    let o = ctp(&[
        "solve",
        "scenarios/scenario1.json",
        "--solver",
        "alm",
        "--max-iter",
        "15",
        "--no-multiresolution",
        "--no-refine",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    let t = common::text(&o);
    assert!(t.contains("iteration limit"), "{t}");
    let sol: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let stage = &sol["stages"][0];
    assert_eq!(stage["status"], "iteration_limit", "{stage}");
    assert_eq!(stage["counters"]["inner_iterations"], 15, "{stage}");
    assert!(stage["iterations"].as_u64().unwrap() <= 15, "{stage}");
}
