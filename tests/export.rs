//! `ctp export --format nl`: the written file describes ctp's own NLP.
//!
//! * Read back ([`ctp_autodiff::nl_read`]), the file's objective, gradient,
//!   constraints and Jacobian equal ctp's at the start and at two
//!   perturbed points, on scenarios 1 and 2, to 1e-12 relative.
//! * CasADi's `NlpBuilder` imports the file and its Ipopt reaches the
//!   objective of ctp's own solve of the same NLP from the same start
//!   within 1e-8 relative (skipped with a message when casadi is not
//!   importable by `python3`).

use ctp::model::scenario::Scenario;
use ctp::pipeline::SolveOptions;
use ctp_autodiff::check::dense_jacobian;
use ctp_autodiff::nl::{Branches, NlOptions};
use ctp_autodiff::nl_read::read_nl;
use ctp_autodiff::num_dual::Dual64;
use ctp_autodiff::Nlp;
use ctp_pipeline::export::{export_nl, write_files, Exported};

fn scenario(name: &str) -> Scenario {
    Scenario::load(format!(
        "{}/scenarios/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn export(name: &str, grid: Option<(usize, usize)>, branches: Branches) -> Exported {
    let opts = SolveOptions {
        collocation: grid.map(|g| g.0),
        control_points: grid.map(|g| g.1),
        multiresolution: false,
        refine: false,
        ..SolveOptions::default()
    };
    let nl = NlOptions {
        branches,
        name: name.into(),
    };
    export_nl(&scenario(name), &opts, &nl, &mut |_| {}).unwrap()
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(1.0)
}

/// The file's values and first derivatives against ctp's at `x` (ctp's
/// variable order).
fn compare_at(ex: &Exported, x: &[f64], what: &str) {
    let files = &ex.files;
    let model = read_nl(&files.nl).unwrap();
    let nlp = &ex.problem;
    let (n, m) = (nlp.num_vars(), nlp.num_cons());
    let xf: Vec<f64> = files.var_order.iter().map(|&v| x[v]).collect();
    let (f, g) = model.eval(&xf);
    assert!(close(f, nlp.objective(x), 1e-12), "{what}: objective {f}");
    let mut own = vec![0.0; m];
    nlp.constraints(x, &mut own);
    for (fr, &r) in files.row_order.iter().enumerate() {
        let g = g[fr] + files.row_constant[fr];
        assert!(
            close(g, own[r], 1e-12),
            "{what}: row {} {g} against {}",
            nlp.con_name(r),
            own[r]
        );
    }
    let mut grad = vec![0.0; n];
    nlp.gradient(x, &mut grad);
    let jac = dense_jacobian(nlp, x);
    for (p, &v) in files.var_order.iter().enumerate() {
        let xd: Vec<Dual64> = xf
            .iter()
            .enumerate()
            .map(|(q, &xq)| {
                let d = Dual64::from(xq);
                if q == p {
                    d.derivative()
                } else {
                    d
                }
            })
            .collect();
        let (fd, gd) = model.eval(&xd);
        assert!(
            close(fd.eps, grad[v], 1e-12),
            "{what}: d objective / d {}: {} against {}",
            nlp.var_name(v),
            fd.eps,
            grad[v]
        );
        for (fr, &r) in files.row_order.iter().enumerate() {
            assert!(
                close(gd[fr].eps, jac[r * n + v], 1e-12),
                "{what}: d {} / d {}: {} against {}",
                nlp.con_name(r),
                nlp.var_name(v),
                gd[fr].eps,
                jac[r * n + v]
            );
        }
    }
}

/// The start and two points near it (a deterministic spread of 1e-3 and
/// 1e-2 of each variable's scale).
fn points(x0: &[f64]) -> Vec<Vec<f64>> {
    let bent = |amp: f64| -> Vec<f64> {
        x0.iter()
            .enumerate()
            .map(|(i, &v)| v + amp * v.abs().max(1.0) * ((i as f64) * 0.7).sin())
            .collect()
    };
    vec![x0.to_vec(), bent(1e-3), bent(1e-2)]
}

fn file_equals_ctp(name: &str, grid: Option<(usize, usize)>) {
    for branches in [Branches::IfThenElse, Branches::Products] {
        let ex = export(name, grid, branches);
        assert!(ex.recorded.value_gap <= 1e-12, "{}", ex.recorded.value_gap);
        for (k, x) in points(ex.problem.initial_point()).iter().enumerate() {
            compare_at(&ex, x, &format!("{name} {branches:?} point {k}"));
        }
    }
}

#[test]
fn the_file_of_scenario_1_has_ctps_values_and_derivatives() {
    file_equals_ctp("scenario1", Some((20, 10)));
}

#[test]
fn the_file_of_scenario_2_has_ctps_values_and_derivatives() {
    file_equals_ctp("scenario2", Some((20, 10)));
}

/// Expression terms with the nonsmooth functions (each a branch) and
/// `atan2`, a pairwise one among them: the same agreement (at points away
/// from the kinks, where the two one-sided derivatives differ: the start
/// has both aircraft level at one altitude).
#[test]
fn expression_terms_with_branches_are_exported_exactly() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/scenario1.json");
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    json["terms"] = serde_json::json!([
        {"name": "kinks", "kind": "path", "lower": -1e9,
         "expr": "min(v, 180) - abs(gamma - 0.3) * 10 + max(h, 2500) * 1e-3 + atan2(vy, vx)"},
        {"name": "level", "kind": "running_cost", "weight": 0.01, "expr": "abs(n_x - 0.5) + max(n_h, 0.3)"},
        {"name": "apart", "kind": "pairwise", "lower": -1e9, "expr": "abs(a.x - b.x + 123) + min(a.h, b.h + 100)"}
    ]);
    let sc = Scenario::from_json_str(&json.to_string()).unwrap();
    let opts = SolveOptions {
        collocation: Some(10),
        control_points: Some(8),
        multiresolution: false,
        refine: false,
        separation_margin: f64::INFINITY,
        ..SolveOptions::default()
    };
    for branches in [Branches::IfThenElse, Branches::Products] {
        let nl = NlOptions {
            branches,
            name: "terms".into(),
        };
        let ex = export_nl(&sc, &opts, &nl, &mut |_| {}).unwrap();
        assert!(ex.files.stats.branches > 0);
        assert!(ex
            .problem
            .row_specs()
            .iter()
            .any(|r| r.name.contains("apart")));
        for (k, x) in points(ex.problem.initial_point()).iter().enumerate() {
            compare_at(&ex, x, &format!("expression terms {branches:?} point {k}"));
        }
    }
}

#[test]
fn the_three_files_are_written_and_the_names_line_up() {
    let ex = export("scenario1", Some((10, 8)), Branches::IfThenElse);
    let dir = std::env::temp_dir().join(format!("ctp-export-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let paths = write_files(&ex.files, &dir.join("s1.nl")).unwrap();
    let nl = std::fs::read_to_string(&paths[0]).unwrap();
    assert!(nl.starts_with("g3 "));
    let rows: Vec<String> = std::fs::read_to_string(&paths[1])
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    let cols: Vec<String> = std::fs::read_to_string(&paths[2])
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    let nlp = &ex.problem;
    assert_eq!(rows.len(), nlp.num_cons() + 1);
    assert_eq!(rows.last().unwrap(), "objective");
    assert_eq!(cols.len(), nlp.num_vars());
    for (p, &v) in ex.files.var_order.iter().enumerate() {
        assert_eq!(cols[p], nlp.var_name(v));
    }
    for (p, &r) in ex.files.row_order.iter().enumerate() {
        assert_eq!(rows[p], nlp.con_name(r));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

const CASADI: &str = r#"
import json, sys
import casadi as ca
nl = ca.NlpBuilder()
nl.import_nl(sys.argv[1])
x = ca.vertcat(*nl.x)
s = ca.nlpsol("s", "ipopt", {"x": x, "f": nl.f, "g": ca.vertcat(*nl.g)},
              {"expand": True, "print_time": 0,
               "ipopt": {"print_level": 0, "tol": 1e-10, "max_iter": 500}})
r = s(x0=nl.x_init, lbx=nl.x_lb, ubx=nl.x_ub, lbg=nl.g_lb, ubg=nl.g_ub)
print(json.dumps({"f": float(r["f"]), "status": s.stats()["return_status"]}))
"#;

fn casadi_available() -> bool {
    std::process::Command::new("python3")
        .args(["-c", "import casadi"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// ctp's own solve of the exported NLP from its start.
fn ctp_objective(ex: &Exported) -> f64 {
    let name = if cfg!(feature = "ipopt") {
        "ipopt"
    } else {
        "sqp"
    };
    let solver = ctp::registry().get(name).unwrap();
    let settings = ctp::solvers::Settings::default()
        .with_max_iterations(500)
        .with_optimality_tol(1e-10);
    let out = solver.solve(&ex.problem, &settings, None).unwrap();
    assert_eq!(
        out.status,
        ctp::solvers::Status::Converged,
        "{}",
        out.message
    );
    out.objective
}

fn casadi_reaches_ctps_objective(name: &str, grid: (usize, usize)) {
    if !casadi_available() {
        eprintln!("skipped: python3 cannot import casadi (bash .ci/setup installs it)");
        return;
    }
    let ex = export(name, Some(grid), Branches::Products);
    let dir = std::env::temp_dir().join(format!("ctp-export-casadi-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let paths = write_files(&ex.files, &dir.join(format!("{name}.nl"))).unwrap();
    let out = std::process::Command::new("python3")
        .args(["-c", CASADI])
        .arg(&paths[0])
        .output()
        .unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "casadi failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let last = stdout.lines().last().unwrap_or("");
    let v: serde_json::Value = serde_json::from_str(last).unwrap();
    assert_eq!(v["status"], "Solve_Succeeded", "{last}");
    let f_casadi = v["f"].as_f64().unwrap();
    let f_ctp = ctp_objective(&ex);
    let rel = (f_casadi - f_ctp).abs() / f_ctp.abs();
    eprintln!("{name}: CasADi J = {f_casadi:.15e}, ctp J = {f_ctp:.15e}, relative {rel:.1e}");
    assert!(rel <= 1e-8, "{name}: CasADi {f_casadi} against ctp {f_ctp}");
}

#[test]
fn casadi_reaches_ctps_objective_on_scenario_1() {
    casadi_reaches_ctps_objective("scenario1", (20, 10));
}

#[test]
fn casadi_reaches_ctps_objective_on_scenario_2() {
    casadi_reaches_ctps_objective("scenario2", (20, 10));
}
