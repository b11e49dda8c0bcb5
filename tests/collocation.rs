//! Problem 2 by direct collocation against the flat formulation.

use ctp::pipeline::{solve, Formulation, SolveOptions, SolveReport};
use ctp_autodiff::check::check_nlp;
use ctp_autodiff::Nlp;
use ctp_model::collocation::{CollocationProblem, CollocationSolution};
use ctp_model::scenario::Scenario;
use ctp_model::verify::{check, CheckOptions};
use ctp_model::Mission;

fn scenario(name: &str) -> Scenario {
    Scenario::load(format!(
        "{}/scenarios/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

/// Deterministic pseudo-random numbers in [-1, 1] (`rand`'s seeded
/// xoshiro256++: the same numbers on every run).
struct Noise(rand::rngs::Xoshiro256PlusPlus);
impl Noise {
    fn new(seed: u64) -> Self {
        Self(rand::SeedableRng::seed_from_u64(seed))
    }
    fn next(&mut self) -> f64 {
        rand::RngExt::random_range(&mut self.0, -1.0..=1.0)
    }
}

/// The straight-line guess bent, perturbed node by node, and with
/// different durations per vehicle (so that the later vehicle's collision
/// tau falls between nodes).
fn perturbed(sol: &CollocationSolution, rng: &mut Noise) -> CollocationSolution {
    let mut s = sol.clone();
    for (j, v) in s.vehicles.iter_mut().enumerate() {
        v.duration_s *= 1.0 + 0.09 * j as f64 + 0.02 * rng.next();
        for (n, (x, u)) in v.states.iter_mut().zip(&mut v.controls).enumerate() {
            let amp = [400.0, 400.0, 150.0, 15.0, 0.1, 0.2];
            for (k, a) in amp.iter().enumerate() {
                x[k] += a * rng.next();
            }
            x[0] += 1500.0 * (n as f64 * 0.7).sin();
            for c in u.iter_mut() {
                *c += 0.3 * rng.next();
            }
        }
    }
    s
}

#[test]
fn collocation_nlp_derivatives_match_finite_differences() {
    let mut rng = Noise::new(7);
    for name in ["scenario1", "scenario2"] {
        let mission = Mission::from_scenario(&scenario(name));
        let cp = CollocationProblem::new(mission, 6).unwrap();
        for round in 0..2 {
            let start = perturbed(&cp.initial_guess(), &mut rng);
            let nlp = cp.build(&start).unwrap();
            assert_eq!(nlp.num_vars(), cp.mission.vehicles.len() * (9 * 7 + 1));
            let x = nlp.initial_point().to_vec();
            let lambda: Vec<f64> = (0..nlp.num_cons()).map(|_| rng.next()).collect();
            let rep = check_nlp(&nlp, &x, 0.7, &lambda, 1e-6, None);
            assert!(
                rep.gradient < 1e-6 && rep.jacobian < 1e-6 && rep.hessian < 1e-6,
                "{name} round {round}: derivative mismatch {rep:?}"
            );
        }
    }
}

#[test]
fn encode_decode_and_resample_round_trip() {
    let mission = Mission::from_scenario(&scenario("scenario2"));
    let cp = CollocationProblem::new(mission, 10).unwrap();
    let g = cp.initial_guess();
    let x = cp.encode(&g).unwrap();
    let back = cp.decode(&x);
    for (a, b) in g.vehicles.iter().zip(&back.vehicles) {
        assert!((a.duration_s - b.duration_s).abs() < 1e-9);
        for (p, q) in a.states.iter().zip(&b.states) {
            for k in 0..6 {
                assert!((p[k] - q[k]).abs() < 1e-9 * p[k].abs().max(1.0));
            }
        }
    }
    // the straight line at constant speed: resampling is exact
    let r = g.resample(20);
    let direct = CollocationProblem::new(cp.mission.clone(), 20)
        .unwrap()
        .initial_guess();
    for (a, b) in r.vehicles.iter().zip(&direct.vehicles) {
        for (p, q) in a.states.iter().zip(&b.states) {
            for k in 0..6 {
                assert!(
                    (p[k] - q[k]).abs() < 1e-6 * p[k].abs().max(1.0),
                    "{p:?} {q:?}"
                );
            }
        }
    }
}

fn opts(formulation: Formulation, solver: &str, collocation: Option<usize>) -> SolveOptions {
    SolveOptions {
        formulation,
        solver: solver.into(),
        collocation,
        ..SolveOptions::default()
    }
}

/// What the collocation result must satisfy, and what the independent
/// check of its fitted spline reports.
fn assert_collocation_result(r: &SolveReport, flat: &SolveReport) {
    assert!(r.status.is_success(), "collocation: {}", r.status);
    assert!(
        flat.success(),
        "flat: {} / check {}",
        flat.status,
        flat.check.max_violation
    );
    let nlp_obj = r.stages.last().unwrap().objective;
    let rel = (nlp_obj - flat.check.objective).abs() / flat.check.objective;
    assert!(
        rel < 0.02,
        "collocation J = {nlp_obj}, flat J = {}: {:.2} % apart",
        flat.check.objective,
        100.0 * rel
    );
    // the flat NLP has far fewer variables (9 (N_c + 1) + 1 against
    // 3 m + 1 per vehicle); it is not sparser: each flat row reads 12 to 32
    // variables, a collocation row 2 to 19, see the report's table
    assert!(
        r.sizes[0] > 3 * flat.sizes[0],
        "{:?} vs {:?}",
        r.sizes,
        flat.sizes
    );

    // dynamics defects, evaluated here in plain f64 from the raw nodes
    let sol = r.collocation.as_ref().expect("raw nodes kept");
    let cp = CollocationProblem::new(r.mission.clone(), sol.vehicles[0].taus.len() - 1).unwrap();
    let defect = cp.max_defect(sol);
    assert!(defect <= 1e-6, "largest trapezoidal defect {defect:e}");
    // the same trapezoid written out here with Problem 2's dynamics (22)
    let p2 = ctp_model::Problem1::new(r.mission.clone()).to_virtual_time();
    for v in &sol.vehicles {
        for n in 0..v.taus.len() - 1 {
            let u = |k: usize| ctp_model::flatness::Controls {
                a: v.controls[k][0],
                n_x: v.controls[k][1],
                b: v.controls[k][2],
            };
            let f0 = p2.dynamics(&v.states[n], &u(n), v.duration_s);
            let f1 = p2.dynamics(&v.states[n + 1], &u(n + 1), v.duration_s);
            let h = v.taus[n + 1] - v.taus[n];
            for i in 0..6 {
                let d = v.states[n + 1][i] - v.states[n][i] - 0.5 * h * (f0[i] + f1[i]);
                let unit = [1000.0, 1000.0, 1000.0, 100.0, 1.0, 1.0][i];
                assert!(
                    (d / unit).abs() <= 1e-6,
                    "{} defect {i} at {n}: {d}",
                    v.name
                );
            }
        }
    }

    // The fitted splines: what the independent check reports. The
    // collocation optimum rides the envelope (n_x, v, bank, n_h) and the
    // no-fly zones at the nodes and switches its controls from one node to
    // the next; no C2 cubic spline through those nodes keeps the path rows
    // between (and, with m = 20, at) the nodes, so the fine-grid check of
    // the path rows fails. The boundary conditions, the timing and the
    // separation hold (the end control points are fitted exactly), and the
    // spline integrates consistently.
    let rep = &r.check;
    assert!(!rep.holds(), "the fitted spline unexpectedly passes");
    for v in &rep.violations {
        let path = [
            ".h[", ".v[", ".gamma[", ".mu_hi[", ".mu_lo[", ".n_x[", ".n_h[", ".nofly.", ".threat.",
            ".area.",
        ]
        .iter()
        .any(|k| v.name.contains(k));
        assert!(path, "a non-path condition fails: {} {}", v.name, v.detail);
    }
    assert!(rep.max_integration_deviation_m < rep.integration_tolerance_m);
    assert!(rep.min_separation_m >= r.mission.safety_radius);
    // the recomputed objective of the spline stays with the NLP's
    assert!(
        (rep.objective - nlp_obj).abs() < 0.01 * nlp_obj,
        "{} vs {nlp_obj}",
        rep.objective
    );
    // the check of the file is the same check
    let file = ctp::output::solution_file(r);
    assert!(file.extra.contains_key("collocation"));
    let traj = ctp::output::trajectories(&r.mission, &file);
    let again = check(&r.mission, &traj, &CheckOptions::for_mission(&r.mission));
    assert_eq!(again.violations.len(), rep.violations.len());
}

/// Scenario 1 with the SQP backend, both formulations on the same grid
/// (N_c = 25: a collocation solve with the dense SQP on the scenario's
/// 100 intervals takes more than ten minutes, see the report).
#[test]
fn scenario1_sqp_flat_and_collocation_agree() {
    let sc = scenario("scenario1");
    let flat = solve(&sc, &opts(Formulation::Flat, "sqp", Some(25))).unwrap();
    let col = solve(&sc, &opts(Formulation::Collocation, "sqp", Some(25))).unwrap();
    assert_eq!(col.formulation, Formulation::Collocation);
    assert_collocation_result(&col, &flat);
}

/// Scenario 1 with Ipopt on the scenario's own grids (25, 50, 100).
#[cfg(feature = "ipopt")]
#[test]
fn scenario1_ipopt_flat_and_collocation_agree() {
    let sc = scenario("scenario1");
    let flat = solve(&sc, &opts(Formulation::Flat, "ipopt", None)).unwrap();
    let col = solve(&sc, &opts(Formulation::Collocation, "ipopt", None)).unwrap();
    assert_collocation_result(&col, &flat);
}
