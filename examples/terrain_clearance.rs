//! Worked example: a new constraint term, written outside the framework.
//!
//! Terrain clearance over an analytic terrain (a Gaussian hill):
//! `h(tau_n) - terrain(x(tau_n), y(tau_n)) >= clearance` at every
//! collocation point, added to Problem 4 through the [`Extension`] trait.
//! The term is written once, generic over the scalar; ctp derives its exact
//! Jacobian and Hessian.
//!
//! Run: `cargo run --release --example terrain_clearance [scenario.json]`

use ctp::autodiff::{check::check_nlp, Nlp, Out, ProblemBuilder, RowSpec, Scalar, Term};
use ctp::model::bspline::BasisAt;
use ctp::model::scaling::KM;
use ctp::model::scenario::Scenario;
use ctp::model::terms::point_from;
use ctp::model::{BuildContext, Extension, Mission, Problem1};
use ctp::solvers::{backend, Settings};

/// An analytic terrain: Gaussian hills `(x, y, height, width)` in metres.
#[derive(Clone, Debug)]
pub struct Terrain {
    /// The hills.
    pub hills: Vec<[f64; 4]>,
}

impl Terrain {
    /// Terrain height at (x, y), generic over the scalar.
    pub fn height<S: Scalar>(&self, x: S, y: S) -> S {
        let mut h = S::from(0.0);
        for &[cx, cy, height, width] in &self.hills {
            let dx = (x - cx) / width;
            let dy = (y - cy) / width;
            h += (-(dx * dx + dy * dy) * 0.5).exp() * height;
        }
        h
    }
}

/// The term: clearance above the terrain (km) at one collocation point.
/// It reads the four control points that are nonzero there (12 variables).
#[derive(Clone, Debug)]
pub struct Clearance {
    /// Spline basis at the point.
    pub basis: BasisAt,
    /// The terrain.
    pub terrain: Terrain,
}

impl Term<12> for Clearance {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 12], out: &mut Out<'_, S>) {
        let p = point_from(x, 0, &self.basis.n).p;
        out.set(0, (p[2] - self.terrain.height(p[0], p[1])) / KM);
    }
}

/// The extension that adds one clearance row per vehicle and collocation point.
pub struct TerrainClearance {
    /// The terrain.
    pub terrain: Terrain,
    /// Minimum clearance, m.
    pub clearance_m: f64,
}

impl Extension for TerrainClearance {
    fn name(&self) -> &str {
        "terrain-clearance"
    }
    fn add_terms(&self, ctx: &BuildContext<'_>, b: &mut ProblemBuilder) -> Result<(), String> {
        for (j, v) in ctx.mission.vehicles.iter().enumerate() {
            for n in 0..=ctx.n_c {
                let tau = n as f64 / ctx.n_c as f64;
                let (basis, vars) = ctx.point_vars(j, tau);
                let row = RowSpec::ge(format!("{}.clearance[{n}]", v.name), self.clearance_m / KM);
                b.add_constraint(
                    format!("{}.clearance[{n}]", v.name),
                    Clearance {
                        basis,
                        terrain: self.terrain.clone(),
                    },
                    vars,
                    vec![row],
                );
            }
        }
        Ok(())
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "scenarios/scenario1.json".into());
    run(&path)
}

/// The example on the scenario at `path`.
pub fn run(path: &str) -> Result<(), Box<dyn std::error::Error>> {
    let scenario = Scenario::load(path)?;
    let mission = Mission::from_scenario(&scenario);
    // a 2.6 km hill 1.5 km short of UCAV1's release point: the descent to
    // the 2 km release altitude must clear it by 300 m
    let terrain = Terrain {
        hills: vec![[4300.0, 27500.0, 2600.0, 1500.0]],
    };
    let mut d = mission.discretization.clone();
    d.collocation_intervals = 25;
    let mut p4 = Problem1::new(mission.clone())
        .to_virtual_time()
        .to_flat_outputs()
        .discretize(d)?;
    p4.add_extension(Box::new(TerrainClearance {
        terrain: terrain.clone(),
        clearance_m: 300.0,
    }));
    let start = p4.initial_guess();
    let nlp = p4.build(&start)?;

    // the new term's exact derivatives agree with finite differences
    let x0 = nlp.initial_point().to_vec();
    let lambda: Vec<f64> = (0..nlp.num_cons())
        .map(|i| ((i * 37 % 11) as f64 - 5.0) / 5.0)
        .collect();
    let vars: Vec<usize> = (0..nlp.num_vars()).step_by(5).collect();
    let rep = check_nlp(&nlp, &x0, 1.0, &lambda, 1e-6, Some(&vars));
    println!(
        "derivative check: gradient {:.1e}, Jacobian {:.1e}, Hessian {:.1e}",
        rep.gradient, rep.jacobian, rep.hessian
    );
    assert!(rep.max() < 1e-6, "derivative mismatch: {rep:?}");

    let solver = backend("sqp")?;
    let out = solver.solve(&nlp, &Settings::default().with_max_iterations(300), None)?;
    let traj = p4.decode(&out.x);
    let clearance = |t: &ctp::model::Trajectory, tau: f64| {
        let p = t.spline.eval(tau).p;
        p[2] - terrain.height(p[0], p[1])
    };
    let n_c = 25;
    let at_points = traj
        .iter()
        .flat_map(|t| (0..=n_c).map(move |n| (t, n as f64 / n_c as f64)))
        .map(|(t, tau)| clearance(t, tau))
        .fold(f64::INFINITY, f64::min);
    let fine = traj
        .iter()
        .flat_map(|t| (0..=500).map(move |i| (t, i as f64 / 500.0)))
        .map(|(t, tau)| clearance(t, tau))
        .fold(f64::INFINITY, f64::min);
    println!(
        "status {}, {} iterations, J = {:.6}, lowest clearance: {:.1} m at the collocation points, {:.1} m on a 500-point grid",
        out.status, out.iterations, out.objective, at_points, fine
    );
    if !out.status.is_success() {
        return Err(format!("solve did not converge: {}", out.status).into());
    }
    if at_points < 300.0 - 1e-3 {
        return Err(format!("clearance {at_points} m below 300 m at a collocation point").into());
    }
    if at_points > 310.0 {
        return Err(format!(
            "the terrain should constrain the solution (lowest clearance {at_points} m)"
        )
        .into());
    }
    Ok(())
}
