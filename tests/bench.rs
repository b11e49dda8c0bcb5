//! `ctp generate` and the pieces of `ctp bench`: generated scenarios are
//! deterministic, valid and solvable; the report assembly and the exponent
//! fit are right on synthetic numbers. (`ctp bench --quick` itself is too
//! slow and noisy for a test.)

use ctp::bench::{
    fastest_ratios, fit_power_law, peer_ratios, scaling_fits, BenchReport, CaseRecord, EvalRow,
    Meta, PeerRow, PeerSection, ProfileRow, ScalingSection, SolveRow,
};
use ctp::model::scenario::Scenario;
use ctp::solvers::Status;
use std::process::Output;

mod common;
use common::{ctp, tmp};

fn ok(o: &Output) -> String {
    assert_eq!(
        o.status.code(),
        Some(0),
        "stdout: {}\nstderr: {}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout.clone()).unwrap()
}

#[test]
fn generate_is_deterministic_and_seed_dependent() {
    let a = ok(&ctp(&["generate", "--vehicles", "3", "--seed", "5"]));
    let b = ok(&ctp(&["generate", "--vehicles", "3", "--seed", "5"]));
    let c = ok(&ctp(&["generate", "--vehicles", "3", "--seed", "6"]));
    assert_eq!(a, b, "same seed, same bytes");
    assert_ne!(a, c, "different seed, different scenario");
    let d = tmp("det");
    let p = d.join("g.json");
    ok(&ctp(&[
        "generate",
        "--vehicles",
        "3",
        "--seed",
        "5",
        "--out",
        p.to_str().unwrap(),
    ]));
    assert_eq!(
        std::fs::read_to_string(&p).unwrap(),
        a,
        "--out writes the same bytes"
    );
}

#[test]
fn generated_scenarios_validate() {
    for n in [1, 2, 4, 8, 16] {
        for seed in [0, 1, 2, 99] {
            let text = ok(&ctp(&[
                "generate",
                "--vehicles",
                &n.to_string(),
                "--seed",
                &seed.to_string(),
            ]));
            let sc =
                Scenario::from_json_str(&text).unwrap_or_else(|e| panic!("n {n} seed {seed}: {e}"));
            assert_eq!(sc.vehicles.len(), n);
            assert_eq!(sc.targets.len(), n);
            // scenario 1's weapon model and limits
            let s1 = Scenario::load(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/scenarios/scenario1.json"
            ))
            .unwrap();
            assert_eq!(sc.weapon, s1.weapon);
            assert_eq!(sc.limits, s1.limits);
            // attack headings roughly north
            for v in &sc.vehicles {
                assert!((75.0..=105.0).contains(&v.attack_heading_deg));
            }
        }
    }
}

#[test]
fn generate_rejects_zero_vehicles() {
    let o = ctp(&["generate", "--vehicles", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--vehicles"));
}

/// Two vehicles, sqp, N_c = 25 and m = 12 written into the scenario (so
/// that `ctp check` judges the same grid), solved and checked.
#[test]
fn generated_two_vehicle_scenarios_solve_and_check() {
    for seed in ["1", "2"] {
        let text = ok(&ctp(&["generate", "--vehicles", "2", "--seed", seed]));
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        v["discretization"]["collocation_intervals"] = 25.into();
        v["discretization"]["control_points"] = 12.into();
        v["discretization"]["multiresolution"] = serde_json::json!([25]);
        let d = tmp(&format!("solve{seed}"));
        let sc = d.join("g.json");
        let sol = d.join("sol.json");
        std::fs::write(&sc, serde_json::to_string_pretty(&v).unwrap()).unwrap();
        let (sc, sol) = (sc.to_str().unwrap(), sol.to_str().unwrap());
        let out = ok(&ctp(&[
            "solve", sc, "--solver", "sqp", "--quiet", "--out", sol,
        ]));
        assert!(out.contains("converged"), "{out}");
        let chk = ok(&ctp(&["check", sc, sol]));
        assert!(chk.contains("check holds"), "{chk}");
    }
}

#[test]
fn bench_case_child_reports_a_record() {
    let out = ok(&ctp(&[
        "bench",
        "--case-vehicles",
        "2",
        "--case-collocation",
        "10",
        "--case-solver",
        "sqp",
        "--time-limit",
        "60",
    ]));
    let rec: CaseRecord = serde_json::from_str(out.trim()).unwrap();
    assert_eq!((rec.vehicles, rec.collocation), (2, 10));
    assert!(rec.iterations > 0);
    assert!(rec.peak_rss_kb >= rec.rss_start_kb && rec.rss_start_kb > 0);
    // 2 vehicles x (3 coordinates x 20 control points + T)
    assert_eq!(rec.sizes[0], 122);
    assert!(!rec.within_reach);
}

#[test]
fn bench_case_child_keeps_the_pairs_within_reach() {
    let args = |reach: bool| {
        let mut a = vec![
            "bench",
            "--case-vehicles",
            "4",
            "--case-collocation",
            "10",
            "--case-solver",
            "sqp",
            "--time-limit",
            "60",
        ];
        if reach {
            a.push("--case-within-reach");
        }
        let out = ok(&ctp(&a));
        serde_json::from_str::<CaseRecord>(out.trim()).unwrap()
    };
    let (every, reach) = (args(false), args(true));
    assert!(!every.within_reach && reach.within_reach);
    assert!(every.status.is_success() && reach.status.is_success());
    // the same variables; the far pairs' separation rows left out
    assert_eq!(every.sizes[0], reach.sizes[0]);
    assert!(
        reach.sizes[1] < every.sizes[1],
        "{:?} {:?}",
        reach.sizes,
        every.sizes
    );
}

#[test]
fn bench_rejects_unknown_solver() {
    let o = ctp(&["bench", "--quick", "--solvers", "snopt"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("snopt"));
}

#[test]
fn fit_recovers_exact_exponents() {
    let mut pts = Vec::new();
    for nc in [25.0, 50.0, 100.0, 200.0] {
        for nv in [2.0, 4.0, 8.0f64] {
            pts.push((nc, nv, 3.0 * f64::powf(nc, 1.5) * nv.powf(2.2)));
        }
    }
    let f = fit_power_law("t", &pts).unwrap();
    assert!((f.exponent_nc.unwrap() - 1.5).abs() < 1e-9, "{f:?}");
    assert!((f.exponent_nv.unwrap() - 2.2).abs() < 1e-9, "{f:?}");
    assert!((f.r2 - 1.0).abs() < 1e-9);
    assert_eq!(f.points, 12);
}

#[test]
fn fit_with_noise_one_regressor_and_bad_points() {
    // multiplicative noise of +-5%, deterministic
    let noise = [1.05, 0.95, 1.02, 0.98, 1.0, 1.04, 0.96, 1.01];
    let pts: Vec<(f64, f64, f64)> = (0..8)
        .map(|k| {
            let nc = 10.0 * 2f64.powi(k);
            (nc, 4.0, 0.5 * nc.powf(0.8) * noise[k as usize])
        })
        .collect();
    let f = fit_power_law("t", &pts).unwrap();
    assert!(f.exponent_nv.is_none(), "N_v did not vary");
    assert!((f.exponent_nc.unwrap() - 0.8).abs() < 0.02, "{f:?}");
    assert!(f.r2 > 0.99 && f.r2 < 1.0);
    // non-positive and non-finite values are left out
    let mut bad = pts.clone();
    bad.push((5.0, 4.0, 0.0));
    bad.push((7.0, 4.0, f64::NAN));
    assert_eq!(fit_power_law("t", &bad).unwrap(), f);
    assert!(fit_power_law("t", &pts[..1]).is_none());
    assert!(fit_power_law("t", &[(10.0, 2.0, 1.0), (10.0, 2.0, 2.0)]).is_none());
}

fn solve_row(sc: &str, solver: &str, regime: &str, backend_s: f64, status: Status) -> SolveRow {
    SolveRow {
        scenario: sc.into(),
        solver: solver.into(),
        regime: regime.into(),
        collocation: 100,
        status,
        check_holds: false,
        iterations: 40,
        wall_s: backend_s + 0.1,
        backend_s,
        eval_s: 0.25 * backend_s,
        objective: 0.5 * (1.0 + backend_s * 1e-6),
        sizes: [122, 3000, 30000, 1300],
    }
}

fn case(n_v: usize, n_c: usize) -> CaseRecord {
    let iterations = 50;
    CaseRecord {
        vehicles: n_v,
        collocation: n_c,
        within_reach: false,
        solver: "ipopt".into(),
        status: Status::Converged,
        iterations,
        // time per iteration 1e-4 N_c N_v^2
        solve_s: 1e-4 * n_c as f64 * (n_v * n_v) as f64 * iterations as f64,
        eval_s: 0.1,
        sizes: [61 * n_v, 30 * n_v * n_c, 400 * n_v * n_c, 670 * n_v],
        rss_start_kb: 8000,
        peak_rss_kb: 8000 + 10 * (n_v * n_c) as u64,
    }
}

#[test]
fn report_assembly_on_synthetic_numbers() {
    let evals = vec![EvalRow {
        scenario: "s1".into(),
        sizes: [122, 3162, 30000, 1335],
        repetitions: 3,
        build_s: 0.5,
        eval_s: [1e-4, 2e-4, 1e-3, 2e-3, 5e-3],
        hessian_profile: vec![
            ProfileRow {
                kind: "separation".into(),
                terms: 100,
                time_s: 3e-3,
            },
            ProfileRow {
                kind: "UCAV1.envelope".into(),
                terms: 101,
                time_s: 1e-3,
            },
        ],
    }];
    let solves = vec![
        solve_row("s1", "sqp", "single", 4.0, Status::Converged),
        solve_row("s1", "ipopt", "single", 2.0, Status::Converged),
        solve_row("s1", "alm", "single", 1.0, Status::IterationLimit),
        solve_row("s1", "ipopt", "pipeline", 0.5, Status::Converged),
        solve_row("s2", "sqp", "single", 3.0, Status::Stalled),
    ];
    let peers = vec![
        PeerRow {
            scenario: "s1".into(),
            build_s: 1.5,
            solve_s: 1.0,
            eval_s: 0.4,
            iterations: 49,
            objective: 0.5,
            status: "Solve_Succeeded".into(),
        },
        PeerRow {
            scenario: "s2".into(),
            build_s: 2.0,
            solve_s: 6.0,
            eval_s: 2.0,
            iterations: 88,
            objective: 0.5,
            status: "Solve_Succeeded".into(),
        },
    ];
    let ratios = peer_ratios(&solves, &peers, &evals);
    // only the single regime is compared
    assert_eq!(ratios.len(), 4);
    let ip = ratios
        .iter()
        .find(|r| r.scenario == "s1" && r.solver == "ipopt")
        .unwrap();
    assert!((ip.solve_ratio - 2.0).abs() < 1e-12);
    assert!((ip.total_ratio - (0.5 + 2.0) / (1.5 + 1.0)).abs() < 1e-12);
    assert!((ip.objective_rel_diff - 2e-6).abs() < 1e-12);
    // ctp's evaluations 0.25 * 2.0 s against the peer's 0.4 s
    assert!((ip.eval_ratio - 1.25).abs() < 1e-12);
    // ctp's objective 0.5 (1 + 2e-6) is above the peer's 0.5
    assert!(!ip.objective_no_worse);
    let fast = fastest_ratios(&ratios);
    assert_eq!(fast.len(), 2);
    // alm is faster but did not converge: ipopt is the fastest ctp backend
    assert_eq!(
        (fast[0].scenario.as_str(), fast[0].solver.as_str()),
        ("s1", "ipopt")
    );
    // nothing converged on s2: the fastest is quoted anyway, marked
    assert_eq!(fast[1].solver, "sqp");
    assert!((fast[1].solve_ratio - 0.5).abs() < 1e-12);

    let mut cases = Vec::new();
    for n_v in [2, 4] {
        for n_c in [25, 50] {
            cases.push(case(n_v, n_c));
        }
    }
    let fits = scaling_fits(&cases);
    let per_iter = fits
        .iter()
        .find(|f| f.quantity == "time per iteration")
        .unwrap();
    assert!((per_iter.exponent_nc.unwrap() - 1.0).abs() < 1e-9);
    assert!((per_iter.exponent_nv.unwrap() - 2.0).abs() < 1e-9);
    let hess = fits
        .iter()
        .find(|f| f.quantity == "Hessian nonzeros")
        .unwrap();
    assert!(hess.exponent_nc.unwrap().abs() < 1e-9);

    let rep = BenchReport {
        meta: Meta {
            quick: true,
            load_start: [4.5, 4.0, 3.5],
            load_end: [5.0, 4.2, 3.6],
            cpus: 2,
            total_s: 100.0,
            time_limit_s: 15.0,
            solve_grid: 100,
            version: "0.1.0".into(),
            ..Meta::default()
        },
        evals,
        solves,
        peer: PeerSection {
            note: String::new(),
            rows: peers,
            ratios,
        },
        scaling: ScalingSection {
            solver: "ipopt".into(),
            cases: cases.clone(),
            fits,
            fits_within_reach: Vec::new(),
            errors: vec!["N_v 16, N_c 200: exit Some(1): boom".into()],
        },
        exprs: vec![ctp::bench_expr::ExprRow {
            term: "speed_floor".into(),
            expr: "v - (150 + 0.02*h)".into(),
            expr_ns: 440.0,
            rust_ns: 400.0,
        }],
    };
    // the pairs within reach: time per iteration 1e-4 N_c N_v^1.2, fitted
    // apart from the cases with every row
    let mut rep = rep;
    for mut c in cases {
        c.within_reach = true;
        c.solve_s = 1e-4 * c.collocation as f64 * (c.vehicles as f64).powf(1.2) * 50.0;
        rep.scaling.cases.push(c);
    }
    rep.scaling.set_fits();
    let every = &rep.scaling.fits[0];
    assert_eq!(every.quantity, "time per iteration");
    assert!((every.exponent_nv.unwrap() - 2.0).abs() < 1e-9, "{every:?}");
    let reach = &rep.scaling.fits_within_reach[0];
    assert!((reach.exponent_nv.unwrap() - 1.2).abs() < 1e-9, "{reach:?}");
    let md = rep.markdown();
    for needle in [
        "# ctp bench --quick",
        "| every separation row | 2 | 25 | converged |",
        "| pairs within reach | 4 | 50 | converged |",
        "pairs within reach:\n\n- time per iteration: grows as N_c^1.00 N_v^1.20 (R^2 1.00, 4 cases)",
        "load average 4.50 / 4.00 / 3.50",
        "Only ratios within this one run are meaningful",
        "| s1 | 122 | 3162 | 30000 | 1335 | 3 | 500.000 |",
        "| separation | 100 | 3.000 | 75.0% |",
        "| s1 | ipopt | single | 100 | converged | fails | 40 |",
        "**s1: fastest ctp backend / CasADi = 2.00** (ipopt,",
        "**s2: fastest ctp backend / CasADi = 0.50** (sqp, not converged,",
        "- time per iteration: grows as N_c^1.00 N_v^2.00 (R^2 1.00, 4 cases)",
        "failed case: N_v 16, N_c 200",
        "| speed_floor | `v - (150 + 0.02*h)` | 440 | 400 | 1.10 |",
    ] {
        assert!(md.contains(needle), "missing `{needle}` in\n{md}");
    }
    // the JSON report round-trips
    let json = serde_json::to_string_pretty(&rep).unwrap();
    let back: BenchReport = serde_json::from_str(&json).unwrap();
    assert_eq!(back, rep);
}

#[test]
fn report_without_peer_says_skipped() {
    let rep = BenchReport {
        peer: PeerSection {
            note: "skipped: casadi not installed".into(),
            ..PeerSection::default()
        },
        ..BenchReport::default()
    };
    let md = rep.markdown();
    assert!(md.contains("skipped: casadi not installed"));
    assert!(!md.contains("fastest ctp backend"));
}

#[test]
fn report_says_when_where_and_how_it_was_measured() {
    assert_eq!(ctp::bench::utc_date(0), "1970-01-01 00:00 UTC");
    assert_eq!(
        ctp::bench::utc_date(951_782_400 + 3_723),
        "2000-02-29 01:02 UTC"
    );
    assert_eq!(ctp::bench::utc_date(1_798_675_200), "2026-12-31 00:00 UTC");
    let rep = BenchReport {
        meta: Meta {
            started_unix_s: 1_798_675_200,
            machine: "x86_64, Some CPU".into(),
            commit: "0123456789ab".into(),
            command: "ctp bench --quick --out docs/results.md".into(),
            ..Meta::default()
        },
        ..BenchReport::default()
    };
    let md = rep.markdown();
    assert!(
        md.contains("Measured 2026-12-31 00:00 UTC on x86_64, Some CPU, at commit `0123456789ab`, by `ctp bench --quick --out docs/results.md`"),
        "{md}"
    );
    // `--out docs/results.md` writes that page and its JSON beside it
    let d = tmp("paths");
    let page = d.join("docs/results.md");
    let (md_path, json_path) = rep.write(page.to_str().unwrap()).unwrap();
    assert_eq!(
        (md_path.clone(), json_path.clone()),
        (page.clone(), d.join("docs/results.json"))
    );
    assert_eq!(std::fs::read_to_string(&md_path).unwrap(), md);
    let back: BenchReport =
        serde_json::from_str(&std::fs::read_to_string(&json_path).unwrap()).unwrap();
    assert_eq!(back, rep);
    // any other path gets both extensions
    let (a, b) = ctp::bench::report_paths("out/bench");
    assert_eq!(
        (a.to_str().unwrap(), b.to_str().unwrap()),
        ("out/bench.md", "out/bench.json")
    );
}
