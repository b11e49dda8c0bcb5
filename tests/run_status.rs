//! A status tells the truth: a run cut by its time limit says so (never
//! "converged"), every stage's status is in the summary, and a solution
//! file records the terms it was solved with, which `ctp check` holds
//! against the scenario's.

mod common;
use common::{ctp, text, tmp};

#[test]
fn a_run_cut_by_its_time_limit_says_so() {
    let o = ctp(&[
        "solve",
        "scenarios/scenario2.json",
        "--quiet",
        "--time-limit",
        "0.05",
    ]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(t.contains("time limit"), "{t}");
    let status = t.lines().find(|l| l.starts_with("status")).unwrap_or("");
    assert!(
        !status.contains("status                           converged"),
        "{t}"
    );
}

#[test]
fn every_stage_appears_in_the_summary() {
    let o = ctp(&["solve", "scenarios/scenario1.json", "--quiet"]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(0), "{t}");
    let stages = t.lines().find(|l| l.starts_with("stages")).unwrap();
    for n in [
        "grid N_c=25",
        "grid N_c=50",
        "grid N_c=100",
        "refine N_c=100",
    ] {
        assert!(stages.contains(n), "{stages}");
    }
}

#[test]
fn check_names_the_terms_it_does_not_know_as_not_checked() {
    let d = tmp("terms");
    let out = d.join("s1.json");
    let o = ctp(&[
        "solve",
        "scenarios/scenario1.json",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let terms = v["terms"]
        .as_array()
        .expect("the file lists its terms")
        .clone();
    assert!(terms.iter().any(|t| t == "separation"));
    assert!(terms.iter().any(|t| t == "threat.TH1"));
    // the same file, solved (it says) with a term this scenario lacks
    v["terms"]
        .as_array_mut()
        .unwrap()
        .push("terrain_clearance".into());
    let bad = d.join("bad.json");
    std::fs::write(&bad, serde_json::to_string(&v).unwrap()).unwrap();
    let o = ctp(&["check", "scenarios/scenario1.json", bad.to_str().unwrap()]);
    let t = text(&o);
    // everything else is checked and holds: exit 3, the term named; the
    // file's own record gives the term no cost
    assert_eq!(o.status.code(), Some(3), "{t}");
    assert!(
        t.contains("not checked: term `terrain_clearance` is Rust code of another program"),
        "{t}"
    );
    assert!(t.contains("+ 0.000000 of the unchecked terms"), "{t}");
    assert!(t.contains("feasibility                      holds for the terms checked"));
    // the untouched file checks
    let o = ctp(&["check", "scenarios/scenario1.json", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
}

/// A term that is not finite at ctp's start (and stays so when the start is
/// bent) is reported with its rows, vehicle and time, not as a bare
/// "evaluation error".
#[test]
fn a_non_finite_term_is_named_with_vehicle_and_time() {
    use ctp::autodiff::{Out, Scalar};
    use ctp::model::declare::{vehicle_term, Kind, Position, Row, VehicleAt, VehicleTerm};
    struct Bad;
    impl VehicleTerm for Bad {
        type Inputs = Position;
        fn name(&self) -> &str {
            "bad"
        }
        fn kind(&self) -> Kind {
            Kind::Path
        }
        fn rows(&self, _j: usize) -> Vec<Row> {
            vec![Row::at_least("bad", 0.0).scale(1000.0).unit("m")]
        }
        fn eval<S: Scalar>(&self, _j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
            // NaN west of x = 12 km, where both start lines begin
            out.set(0, (s.pos[0] - 12000.0).sqrt());
        }
    }
    let sc = ctp::model::scenario::Scenario::load("scenarios/scenario1.json").unwrap();
    let mut opts = ctp::pipeline::SolveOptions::default();
    opts.terms.vehicle.push(vehicle_term(Bad));
    let mut lines = Vec::new();
    let err = ctp::pipeline::solve_with(&sc, &opts, &mut |l| lines.push(l.to_string()))
        .expect_err("no solve from a start that stays non-finite");
    let e = err.to_string();
    assert!(
        e.contains("UCAV1.bad[0] (value; UCAV1 at t = 0.0 s)"),
        "{e}"
    );
    assert!(e.contains("3 deterministic perturbations"), "{e}");
    assert_eq!(
        lines
            .iter()
            .filter(|l| l.contains("bending the start"))
            .count(),
        3
    );
}

/// A coarse grid only starts the next one: stopped at its iteration budget
/// it is said in the status, and the run's status is the final grid's and
/// the refinement's.
#[test]
fn a_coarse_grid_at_its_budget_is_said_and_does_not_decide() {
    let o = ctp(&[
        "solve",
        "scenarios/scenario2.json",
        "--quiet",
        "--coarse-max-iter",
        "10",
    ]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(0), "{t}");
    let status = t.lines().find(|l| l.starts_with("status")).unwrap();
    assert!(status.contains("converged;"), "{status}");
    assert!(
        status.contains("coarse grids stopped at their warm-start budget")
            && status.contains("stage 1 (grid N_c=25): iteration limit (10 it)"),
        "{status}"
    );
    let stages = t.lines().find(|l| l.starts_with("stages")).unwrap();
    assert!(
        stages.contains("grid N_c=25: iteration limit (10 it)"),
        "{stages}"
    );
    assert!(stages.contains("grid N_c=100: converged"), "{stages}");
}

/// A term whose value and first derivative are finite at ctp's start but
/// whose second derivative is not (`1e308 (x - x_0)^2` at the initial point
/// x_0, which no bend moves; zero elsewhere): values and first derivatives are
/// checked before each solve, second derivatives only when the solver stops
/// at its start. The SQP evaluates second derivatives only for rows with a
/// multiplier, and this row (>= -1 m) never gets one: it solves and checks.
/// Ipopt evaluates every row's: its stop at the start leads to the full
/// check, three bends, and an error naming the second derivative.
#[test]
fn a_term_with_a_non_finite_second_derivative_at_the_start() {
    use ctp::autodiff::{Out, Scalar};
    use ctp::model::declare::{vehicle_term, Kind, Position, Row, VehicleAt, VehicleTerm};
    struct Cusp;
    impl VehicleTerm for Cusp {
        type Inputs = Position;
        fn name(&self) -> &str {
            "cusp"
        }
        fn kind(&self) -> Kind {
            Kind::Path
        }
        fn rows(&self, _j: usize) -> Vec<Row> {
            vec![Row::at_least("cusp", -1.0).scale(1000.0).unit("m")]
        }
        fn eval<S: Scalar>(&self, j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
            // the initial points of scenario 1's aircraft: value and slope
            // 0 there, curvature 2e308 = inf
            let u = s.pos[0] - [10000.0, 17000.0][j];
            out.set(
                0,
                if s.tau == 0.0 {
                    u * (u * 1e308)
                } else {
                    u * 0.0
                },
            );
        }
    }
    let sc = ctp::model::scenario::Scenario::load("scenarios/scenario1.json").unwrap();
    let mut opts = ctp::pipeline::SolveOptions {
        collocation: Some(25),
        multiresolution: false,
        ..Default::default()
    };
    opts.terms.vehicle.push(vehicle_term(Cusp));
    let mut lines = Vec::new();
    let r = ctp::pipeline::solve_with(&sc, &opts, &mut |l| lines.push(l.to_string())).unwrap();
    assert!(r.success(), "{}", r.verdict());
    assert!(
        !lines.iter().any(|l| l.contains("bending the start")),
        "{lines:?}"
    );
    if cfg!(feature = "ipopt") {
        opts.solver = "ipopt".into();
        let mut lines = Vec::new();
        let err = ctp::pipeline::solve_with(&sc, &opts, &mut |l| lines.push(l.to_string()))
            .expect_err("Ipopt needs every row's second derivatives");
        let e = err.to_string();
        assert!(
            e.contains("cusp[0] (second derivative; UCAV1 at t = 0.0 s)"),
            "{e}"
        );
        assert_eq!(
            lines
                .iter()
                .filter(|l| l.contains("bending the start"))
                .count(),
            3,
            "{lines:?}"
        );
    }
}

/// `--max-evals` is the whole run's budget: the backend stops when a count
/// reaches it (what the earlier stages left), the run says `evaluation
/// limit`, and a bad budget is an exit-2 error naming the kind.
#[test]
fn a_run_stopped_by_its_evaluation_budget_says_so() {
    let o = ctp(&[
        "solve",
        "scenarios/scenario1.json",
        "--quiet",
        "--max-evals",
        "jacobian=30",
    ]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    let status = t.lines().find(|l| l.starts_with("status")).unwrap();
    assert!(
        status.contains("evaluation limit") && status.contains("run evaluation budget used up"),
        "{status}"
    );
    let o = ctp(&[
        "solve",
        "scenarios/scenario1.json",
        "--max-evals",
        "hessians=3",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("unknown evaluation kind `hessians`"));
}

/// `ctp compare --max-evals`: the budget reaches every backend's run, and a
/// row stopped by it says `evaluation_limit`.
#[test]
fn compare_takes_the_evaluation_budget() {
    let d = tmp("compare-budget");
    let rep = d.join("report");
    let o = ctp(&[
        "compare",
        "scenarios/scenario1.json",
        "--solvers",
        "sqp,alm",
        "--no-multiresolution",
        "--no-refine",
        "--max-evals",
        "hessian=5",
        "--out",
        rep.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rep.with_extension("json")).unwrap())
            .unwrap();
    for r in v["rows"].as_array().unwrap() {
        assert_eq!(r["status"], "evaluation_limit", "{r}");
    }
}
