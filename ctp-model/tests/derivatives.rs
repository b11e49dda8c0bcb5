//! Exact derivatives of every term agree with central finite differences.

use ctp_autodiff::check::check_nlp;
use ctp_autodiff::{Composed, LinearTerm, Nlp, ProblemBuilder, Term};
use ctp_model::bspline::{Knots, Spline};
use ctp_model::flatness::Controls;
use ctp_model::scenario::Scenario;
use ctp_model::terms::*;
use ctp_model::{Mission, Problem1, Trajectory};

fn scenario(name: &str) -> Mission {
    let path = format!("{}/../scenarios/{name}.json", env!("CARGO_MANIFEST_DIR"));
    Mission::from_scenario(&Scenario::load(path).unwrap())
}

/// Deterministic pseudo-random numbers in [-1, 1].
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

/// A curved, perturbed version of the straight-line guess, with different
/// durations per vehicle.
fn perturbed(start: &[Trajectory], rng: &mut Lcg, amp: f64) -> Vec<Trajectory> {
    start
        .iter()
        .enumerate()
        .map(|(j, t)| {
            let cps = t
                .spline
                .control_points
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let bend = (i as f64 * 0.7).sin() * 1500.0;
                    [
                        p[0] + bend + amp * rng.next(),
                        p[1] + amp * rng.next(),
                        p[2] + 300.0 * (i as f64 * 0.4).cos() + 0.2 * amp * rng.next(),
                    ]
                })
                .collect();
            Trajectory {
                name: t.name.clone(),
                duration: t.duration * (1.0 + 0.07 * j as f64) + 5.0 * rng.next(),
                spline: Spline::new(cps),
            }
        })
        .collect()
}

fn check_problem(nlp: &dyn Nlp, x: &[f64], rng: &mut Lcg, what: &str) {
    let lambda: Vec<f64> = (0..nlp.num_cons()).map(|_| rng.next()).collect();
    let rep = check_nlp(nlp, x, 0.7, &lambda, 1e-6, None);
    assert!(
        rep.gradient < 1e-6 && rep.jacobian < 1e-6 && rep.hessian < 1e-6,
        "{what}: derivative mismatch {rep:?}"
    );
}

#[test]
fn every_term_of_both_scenarios_matches_finite_differences() {
    let mut rng = Lcg(42);
    for name in ["scenario1", "scenario2"] {
        let mission = scenario(name);
        let mut d = mission.discretization.clone();
        d.collocation_intervals = 8;
        let p4 = Problem1::new(mission)
            .to_virtual_time()
            .to_flat_outputs()
            .discretize(d)
            .unwrap();
        for round in 0..3 {
            let start = perturbed(&p4.initial_guess(), &mut rng, 400.0);
            let nlp = p4.build(&start).unwrap();
            let x = nlp.initial_point().to_vec();
            check_problem(&nlp, &x, &mut rng, &format!("{name} round {round}"));
        }
    }
}

#[test]
fn derivatives_hold_near_the_area_boundary() {
    let mut rng = Lcg(7);
    let mut mission = scenario("scenario1");
    // shrink the area so the trajectories run along its edges
    mission.area = [[9990.0, 17010.0], [1990.0, 40000.0]];
    let mut d = mission.discretization.clone();
    d.collocation_intervals = 6;
    let p4 = Problem1::new(mission)
        .to_virtual_time()
        .to_flat_outputs()
        .discretize(d)
        .unwrap();
    let start = perturbed(&p4.initial_guess(), &mut rng, 5.0);
    let nlp = p4.build(&start).unwrap();
    let x = nlp.initial_point().to_vec();
    check_problem(&nlp, &x, &mut rng, "near boundary");
}

/// A problem of one constraint term (added by `add`) on free variables
/// starting at `x`, one `>= 0` row per output.
fn one_term<const N: usize>(
    x: &[f64; N],
    what: &str,
    outputs: usize,
    add: impl FnOnce(&mut ProblemBuilder, [usize; N], Vec<ctp_autodiff::RowSpec>),
) -> ctp_autodiff::Problem {
    let mut b = ProblemBuilder::new();
    let vars: [usize; N] = std::array::from_fn(|i| {
        b.add_var(ctp_autodiff::VarSpec {
            name: format!("v{i}"),
            lo: f64::NEG_INFINITY,
            hi: f64::INFINITY,
            start: x[i],
        })
    });
    let rows = (0..outputs)
        .map(|i| ctp_autodiff::RowSpec::ge(format!("{what}[{i}]"), 0.0))
        .collect();
    add(&mut b, vars, rows);
    b.build().unwrap()
}

/// Single terms through a one-term problem, at random points.
fn check_term<T: Term<N> + Clone, const N: usize>(term: T, x: [f64; N], rng: &mut Lcg, what: &str) {
    let nlp = one_term(&x, what, term.outputs(), |b, vars, rows| {
        b.add_constraint(what, term, vars, rows);
    });
    check_problem(&nlp, &x, rng, what);
}

/// A [`LinearTerm`]: finite differences of the fast path (derivatives with
/// respect to its K inputs, mapped back), and the fast path equal to the
/// plain forward-over-forward derivatives of the composed term.
fn check_linear_term<T: LinearTerm<N, K> + Clone, const N: usize, const K: usize>(
    term: T,
    x: [f64; N],
    rng: &mut Lcg,
    what: &str,
) {
    let fast = one_term(&x, what, term.outputs(), |b, vars, rows| {
        b.add_linear_constraint(what, term.clone(), vars, rows);
    });
    let plain = one_term(&x, what, term.outputs(), |b, vars, rows| {
        b.add_constraint(what, Composed::<T, K>(term.clone()), vars, rows);
    });
    check_problem(&fast, &x, rng, what);
    let m = fast.num_cons();
    let lambda: Vec<f64> = (0..m).map(|i| 0.5 + i as f64).collect();
    let (mut c1, mut c2) = (vec![0.0; m], vec![0.0; m]);
    fast.constraints(&x, &mut c1);
    plain.constraints(&x, &mut c2);
    let nj = fast.jacobian_structure().nnz();
    let (mut j1, mut j2) = (vec![0.0; nj], vec![0.0; nj]);
    fast.jacobian_values(&x, &mut j1);
    plain.jacobian_values(&x, &mut j2);
    let nh = fast.hessian_structure().nnz();
    let (mut h1, mut h2) = (vec![0.0; nh], vec![0.0; nh]);
    fast.hessian_values(&x, 0.0, &lambda, &mut h1);
    plain.hessian_values(&x, 0.0, &lambda, &mut h2);
    for (a, b) in c1
        .iter()
        .chain(&j1)
        .chain(&h1)
        .zip(c2.iter().chain(&j2).chain(&h2))
    {
        assert!(
            (a - b).abs() <= 1e-9 * (1.0 + b.abs()),
            "{what}: linear-input path {a} vs plain {b}"
        );
    }
}

#[test]
fn linear_input_terms_match_their_plain_derivatives() {
    let mut rng = Lcg(11);
    let mission = scenario("scenario2");
    let knots = Knots::new(20);
    for &tau in &[0.0, 0.37, 0.5, 1.0] {
        let basis = knots.basis_at(tau);
        // a climbing turn: control points along an arc, duration 3.1 (x 100 s)
        let mut x = [0.0; 13];
        for i in 0..4 {
            let a = 0.4 * i as f64;
            x[3 * i] = 10.0 + 8.0 * a.cos() + 0.05 * rng.next();
            x[3 * i + 1] = 20.0 + 8.0 * a.sin() + 0.05 * rng.next();
            x[3 * i + 2] = 3.0 + 0.2 * i as f64 + 0.05 * rng.next();
        }
        x[12] = 3.1;
        let x12: [f64; 12] = std::array::from_fn(|i| x[i]);
        let envelope = EnvelopeTerm {
            basis,
            g: mission.g,
            mu: [-1.2, 1.2],
        };
        check_linear_term(envelope, x, &mut rng, "envelope");
        let threats = ThreatTerm {
            basis,
            centers: mission.threats.iter().map(|t| t.center).collect(),
        };
        check_linear_term(threats, x12, &mut rng, "threats");
        let nofly = NoFlyTerm {
            basis,
            centers: mission.no_fly_zones.iter().map(|z| z.center).collect(),
        };
        check_linear_term(nofly, x12, &mut rng, "nofly");
    }
}

#[test]
fn separation_term_differentiates_through_both_durations() {
    let mut rng = Lcg(3);
    let knots = Knots::new(20);
    for &(frac, ratio) in &[(0.3, 0.93), (0.71, 0.88), (1.0, 0.95), (0.05, 1.0)] {
        let early = knots.basis_at(frac);
        let first = SeparationTerm::window_for(&knots, frac * ratio);
        let term = SeparationTerm {
            early,
            frac,
            late_knots: knots.clone(),
            late_first: first,
        };
        let mut x = [0.0; 32];
        for v in x.iter_mut().take(12) {
            *v = 10.0 + rng.next();
        }
        x[12] = 4.5;
        for v in x.iter_mut().take(31).skip(13) {
            *v = 11.0 + rng.next();
        }
        x[31] = 4.5 / ratio;
        check_linear_term(term, x, &mut rng, "separation");
    }
}

#[test]
fn damage_and_radar_terms_match_finite_differences() {
    let mut rng = Lcg(11);
    let mission = scenario("scenario2");
    let knots = Knots::new(20);
    let b1 = knots.basis_at(1.0);
    // terminal control points near the AAR of UCAV2, flying at the target
    let v = &mission.vehicles[1];
    let mut x = [0.0; 13];
    for i in 0..4 {
        let back = (3 - i) as f64 * 900.0;
        let dir = 135f64.to_radians();
        x[3 * i] = (v.aar_center[0] - back * dir.cos()) / 1000.0 + 0.01 * rng.next();
        x[3 * i + 1] = (v.aar_center[1] - back * dir.sin()) / 1000.0 + 0.01 * rng.next();
        x[3 * i + 2] = 2.0 + 0.01 * rng.next();
    }
    x[12] = 4.6;
    let term = DamageCost {
        basis: b1,
        g: mission.g,
        weight: 0.3,
        weapon: mission.weapon_for(1),
    };
    check_linear_term(term, x, &mut rng, "damage");
    let radar = RadarCost {
        basis: knots.basis_at(0.4),
        weight: 0.3 / 25.0,
        radars: mission.radar_models(),
    };
    let x12: [f64; 12] = std::array::from_fn(|i| [6.0, 20.0, 2.0][i % 3] + 0.5 * rng.next());
    check_linear_term(radar, x12, &mut rng, "radar");
    let init = InitialTerm {
        basis: knots.basis_at(0.0),
        g: 9.81,
        position: [1.0, 2.0, 3.0],
        speed: 200.0,
        gamma: 0.1,
        heading: 1.2,
        controls: Controls::from_mu(0.2, 0.1, 1.1),
    };
    let x13: [f64; 13] = std::array::from_fn(|i| {
        if i == 12 {
            3.0
        } else {
            (i as f64) * 0.9 + 0.3 * rng.next()
        }
    });
    check_term(init, x13, &mut rng, "initial");
}
