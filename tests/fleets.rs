//! Fleets: the SQP's sparse path (sparse Cholesky inertia tests, sparse
//! interior-point QP) finishes with its exact tail (the dual active-set QP
//! once the iterate is nearly feasible and stationary) and reaches the
//! dense path's optimum on a generated fleet; before the exact tail it
//! stalled there with a stationarity of 2.6e-3.

use std::collections::BTreeMap;

mod common;
use common::{ctp, text, tmp};

/// The fleet of `n` aircraft (4 or 17: `tests/fleets/g{n}.json`, lanes
/// as `ctp generate` lays them out) copied into a scratch directory of its
/// own: the scenario file's path. The fleets are files so that what these
/// tests measure does not move with the generator's random draws.
fn generated(n: usize, name: &str) -> String {
    let d = tmp(name);
    let sc = d.join(format!("g{n}.json"));
    let src = format!("{}/tests/fleets/g{n}.json", env!("CARGO_MANIFEST_DIR"));
    std::fs::copy(&src, &sc).unwrap_or_else(|e| panic!("{src}: {e}"));
    sc.to_str().unwrap().to_string()
}

/// `ctp solve SC --no-multiresolution --collocation N_C EXTRA...`: one grid
/// of a generated fleet; stdout and stderr.
fn solve_grid(sc: &str, n_c: usize, extra: &[&str]) -> String {
    let n_c = n_c.to_string();
    let mut args = vec!["solve", sc, "--no-multiresolution", "--collocation", &n_c];
    args.extend_from_slice(extra);
    text(&ctp(&args))
}

/// [`solve_grid`] with the solution written: the output and the SQP's
/// per-solve counters summed over the stages.
fn solve_counted(sc: &str, n_c: usize, extra: &[&str]) -> (String, BTreeMap<String, u64>) {
    solve_counted_stages(sc, n_c, extra, usize::MAX)
}

/// [`solve_counted`] over the first `stages` stages only.
fn solve_counted_stages(
    sc: &str,
    n_c: usize,
    extra: &[&str],
    stages: usize,
) -> (String, BTreeMap<String, u64>) {
    let out = std::path::Path::new(sc).with_extension(format!(
        "solution-{}.json",
        extra.join("_").replace(['=', '-', ' '], "")
    ));
    let out = out.to_str().unwrap().to_string();
    let mut args = extra.to_vec();
    args.extend(["--out", out.as_str()]);
    let t = solve_grid(sc, n_c, &args);
    let sol: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&out).unwrap_or_else(|e| panic!("{out}: {e}\n{t}")),
    )
    .unwrap();
    let mut counters = BTreeMap::new();
    for stage in sol["stages"]
        .as_array()
        .expect("stages")
        .iter()
        .take(stages)
    {
        for (k, v) in stage["counters"].as_object().expect("counters") {
            *counters.entry(k.clone()).or_insert(0) += v.as_u64().unwrap();
        }
    }
    (t, counters)
}

/// A counter (0 when never counted).
fn count(c: &BTreeMap<String, u64>, name: &str) -> u64 {
    c.get(name).copied().unwrap_or(0)
}

fn line<'a>(t: &'a str, key: &str) -> &'a str {
    t.lines()
        .find(|l| l.starts_with(key))
        .unwrap_or_else(|| panic!("no `{key}` line in\n{t}"))
}

fn objective(t: &str) -> f64 {
    line(t, "objective J")
        .split_whitespace()
        .last()
        .unwrap()
        .parse()
        .unwrap()
}

#[test]
fn the_sparse_path_converges_on_a_generated_fleet_like_the_dense_one() {
    // 4 aircraft, the sparse linear algebra forced: its plain QPs by
    // clarabel (default `sparse_qp`) and by the interior-point method
    // reach the dense path's optimum.
    let sc = generated(4, "g4");
    let sc = sc.as_str();
    let solve = |la: &str, sparse_qp: &str| {
        let la = format!("linear_algebra={la}");
        let sparse_qp = format!("sparse_qp={sparse_qp}");
        let extra = [
            "--no-refine",
            "--control-points",
            "20",
            "--quiet",
            "--option",
            &la,
            "--option",
            &sparse_qp,
        ];
        solve_counted(sc, 100, &extra)
    };
    let (sparse, c_sparse) = solve("sparse", "clarabel");
    let (ipm, c_ipm) = solve("sparse", "ipm");
    let (dense, c_dense) = solve("dense", "clarabel");
    assert!(count(&c_sparse, "clarabel_qps") > 0, "{c_sparse:?}");
    assert_eq!(count(&c_sparse, "ipm_qps"), 0, "{c_sparse:?}");
    assert!(count(&c_ipm, "ipm_qps") > 0, "{c_ipm:?}");
    assert_eq!(count(&c_ipm, "clarabel_qps"), 0, "{c_ipm:?}");
    // (`sparse_qp` is read on the sparse path only)
    assert_eq!(count(&c_dense, "clarabel_qps"), 0, "{c_dense:?}");
    let b = objective(&dense);
    for t in [&sparse, &ipm, &dense] {
        let stages = line(t, "stages");
        assert!(
            stages.starts_with("stages") && stages.contains("grid N_c=100: converged"),
            "{t}"
        );
        assert!(
            !stages.contains("stalled") && !stages.contains("limit"),
            "{t}"
        );
    }
    for (name, t) in [("clarabel", &sparse), ("ipm", &ipm)] {
        let a = objective(t);
        assert!(
            (a - b).abs() <= 1e-6 * (1.0 + b.abs()),
            "sparse ({name}) J {a} vs dense J {b}"
        );
    }
}

#[test]
fn the_block_by_block_qp_gives_the_dense_qps_optimum_on_a_fleet() {
    // 4 aircraft (244 variables, above block_qp::MIN_VARS): the same solve
    // with the dual QP block by block (default) and as one dense QP
    let sc = generated(4, "g4-blocks");
    let sc = sc.as_str();
    let solve = |blocks: &str| {
        let blocks = format!("qp_blocks={blocks}");
        let extra = ["--control-points", "20", "--option", &blocks];
        solve_counted(sc, 50, &extra)
    };
    let (on, c_on) = solve("true");
    let (off, c_off) = solve("false");
    let by_blocks = count(&c_on, "block_qps");
    assert!(by_blocks >= 5, "{by_blocks} QPs by blocks\n{on}");
    assert_eq!(count(&c_off, "block_qps"), 0, "{off}");
    for t in [&on, &off] {
        assert!(
            line(t, "status").contains("converged, fine-grid check holds"),
            "{t}"
        );
    }
    let (a, b) = (objective(&on), objective(&off));
    assert!(
        (a - b).abs() <= 1e-6 * (1.0 + b.abs()),
        "by blocks J {a} vs dense J {b}"
    );
}

#[test]
fn the_cold_qp_by_interior_point_solves_the_same_first_qp() {
    // 17 aircraft: 1037 variables, above the dense path's cold-QP
    // threshold (1000). The first QP of the cold start by the sparse
    // interior-point method (default), by clarabel or by the dual
    // active-set method from the unconstrained minimum is the same QP: the same step length and
    // the same first iterate to the IPM's tolerance. (The paths after it
    // differ: the penalty steering reads the multipliers.)
    let sc = generated(17, "g17-cold");
    let sc = sc.as_str();
    let solve = |cold: &str| {
        let cold = format!("cold_qp={cold}");
        let extra = [
            "--no-refine",
            "--control-points",
            "20",
            "--max-iter",
            "1",
            "--print-level",
            "2",
            "--option",
            &cold,
        ];
        solve_counted(sc, 10, &extra)
    };
    let (ipm, c_ipm) = solve("ipm");
    let (clarabel, c_clarabel) = solve("clarabel");
    let (dual, c_dual) = solve("dual");
    assert!(ipm.contains("sqp: n = 1037"), "{ipm}");
    // only the first QP: every stage after the first is warm-started
    assert_eq!(count(&c_ipm, "cold_ipm_qps"), 1, "{ipm}");
    assert_eq!(count(&c_clarabel, "cold_clarabel_qps"), 1, "{clarabel}");
    assert_eq!(count(&c_clarabel, "cold_ipm_qps"), 0, "{clarabel}");
    assert_eq!(count(&c_dual, "cold_ipm_qps"), 0, "{dual}");
    assert_eq!(count(&c_dual, "cold_clarabel_qps"), 0, "{dual}");
    let first = |t: &str| -> (f64, f64) { (first_iterate(t, 1), first_step_norm(t)) };
    let (fb, db) = first(&dual);
    for (name, t) in [("ipm", &ipm), ("clarabel", &clarabel)] {
        let (fa, da) = first(t);
        assert!(
            (fa - fb).abs() <= 1e-5 * fb.abs(),
            "{name}: J after the first step: {fa} vs {fb}"
        );
        assert!((da - db).abs() <= 1e-3 * db, "{name}: |d|: {da} vs {db}");
    }
}

#[test]
fn the_elastic_step_stays_within_its_bound() {
    // The same inconsistent start: the elastic QP's step is bounded by
    // `elastic_step_bound` (default 1 in the scaled variables). Unbounded
    // it is 9.4 and the violation after it 751 (60 with the bound).
    let sc = generated(17, "g17-elastic-bound");
    let first = |bound: Option<&str>| -> (f64, f64) {
        let opt = bound.map(|b| format!("elastic_step_bound={b}"));
        let mut extra = FIRST_ITERATE_EVERY_ROW.to_vec();
        if let Some(o) = &opt {
            extra.extend(["--option", o.as_str()]);
        }
        let (t, c) = solve_counted(&sc, 25, &extra);
        assert_eq!(count(&c, "ipm_qp_infeasible"), 1, "{t}");
        assert!(count(&c, "elastic_qps") >= 1, "{t}");
        (first_step_norm(&t), first_iterate(&t, 2))
    };
    let (d_default, v_default) = first(None);
    let (d_half, _) = first(Some("0.5"));
    let (d_free, v_free) = first(Some("1e6"));
    assert!(d_default <= 1.0 + 1e-9, "|d| = {d_default}");
    assert!(d_half <= 0.5 + 1e-9, "|d| = {d_half}");
    assert!(
        d_free > 2.0,
        "unbounded, the step is longer: |d| = {d_free}"
    );
    assert!(v_default < v_free, "violation {v_default} vs {v_free}");
}

#[test]
fn a_stationary_infeasible_iterate_takes_a_feasibility_step() {
    // 4 generated aircraft, every separation row, one grid (N_c = 100,
    // m = 20): iterates that are stationary within the tolerance but not
    // yet feasible take feasibility steps (the QP without what the
    // stationarity residual would gain), and the solve ends sooner: 32
    // iterations against 39 without them (measured), the same J. (With
    // the convexification near feasibility, option `convexify`, both take
    // 25 iterations on this case: the test turns it off to see the steps.)
    let sc = generated(4, "g4-feasibility-steps");
    let run = |steps: &str| {
        let opt = format!("feasibility_steps={steps}");
        let extra = [
            "--no-refine",
            "--separation-margin",
            "inf",
            "--control-points",
            "20",
            "--option",
            opt.as_str(),
            "--option",
            "convexify=false",
        ];
        solve_counted(&sc, 100, &extra)
    };
    let ((with, c_with), (without, c_without)) = (run("true"), run("false"));
    assert!(count(&c_with, "feasibility_steps") > 0, "{with}");
    assert_eq!(count(&c_without, "feasibility_steps"), 0, "{without}");
    for t in [&with, &without] {
        assert!(line(t, "stages").contains("converged"), "{t}");
    }
    let iterations = |t: &str| -> usize {
        line(t, "iterations")
            .split_whitespace()
            .last()
            .unwrap()
            .parse()
            .unwrap()
    };
    assert!(
        iterations(&with) < iterations(&without),
        "{} against {} iterations",
        iterations(&with),
        iterations(&without)
    );
    let (a, b) = (objective(&with), objective(&without));
    assert!((a - b).abs() <= 1e-5 * b, "J {a} against {b}");
}

/// One iteration with every separation row, its QP diagnostics printed.
const FIRST_ITERATE_EVERY_ROW: [&str; 7] = [
    "--no-refine",
    "--separation-margin",
    "inf",
    "--max-iter",
    "1",
    "--print-level",
    "2",
];

/// Column `col` (1: objective, 2: violation) of iteration 1's row of the
/// iteration table.
fn first_iterate(t: &str, col: usize) -> f64 {
    let row = t
        .lines()
        .find(|l| l.split_whitespace().next() == Some("1"))
        .unwrap_or_else(|| panic!("no iteration 1 in\n{t}"));
    row.split_whitespace().nth(col).unwrap().parse().unwrap()
}

/// `|d|` of the first QP step (print level 2).
fn first_step_norm(t: &str) -> f64 {
    let qp = line_containing(t, "sqp:   QP rows");
    qp.split("|d| = ")
        .nth(1)
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

fn line_containing<'a>(t: &'a str, key: &str) -> &'a str {
    t.lines()
        .find(|l| l.contains(key))
        .unwrap_or_else(|| panic!("no `{key}` line in\n{t}"))
}

#[test]
fn an_inconsistent_first_qp_is_not_solved_again_by_each_steering_qp() {
    // 17 aircraft with every separation row at N_c = 25: the linearization
    // at the straight-line start is inconsistent. The interior-point
    // method says so once; the dual active-set method is not asked again,
    // and the steering QPs (other penalties) go to the elastic QP directly:
    // the plain QP does not depend on the penalty.
    let sc = generated(17, "g17-inconsistent");
    // (the first stage: the straight line's durations are not the first
    // iterate's, so a second stage re-places the pairwise windows)
    let (t, c) = solve_counted_stages(&sc, 25, &FIRST_ITERATE_EVERY_ROW, 1);
    assert!(t.contains("sqp: n = 1037"), "{t}");
    // (the interior-point method with row generation: its second QP,
    // with the rows the first one's step violated, is the infeasible one)
    assert_eq!(
        count(&c, "ipm_qp_infeasible"),
        1,
        "the plain QP is tried once:\n{t}"
    );
    assert_eq!(count(&c, "active_set_qps"), 0, "{t}");
    assert!(count(&c, "elastic_qps") >= 2, "steering QPs: {c:?}");
    let qp = line_containing(&t, "sqp:   QP rows");
    assert!(qp.contains("lin. violation"), "{qp}");
    assert!(t.contains("iteration limit after 1 iterations"), "{t}");
}
