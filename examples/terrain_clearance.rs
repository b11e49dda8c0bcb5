//! Worked example: a new constraint, declared once.
//!
//! Terrain clearance over an analytic terrain (a Gaussian hill):
//! `h - terrain(x, y) >= 300 m` at **all** times. The term is one
//! declaration against the aircraft's state (SI units), generic over the
//! scalar; the framework gives it exact sparse derivatives, rows at the
//! collocation points, refinement between them, the fine-grid check and
//! the collocation baseline, with no extra code.
//!
//! Run: `cargo run --release --example terrain_clearance [scenario.json] [sqp|ipopt|alm]`

use ctp::autodiff::{check::check_term, Out, Scalar};
use ctp::model::declare::{vehicle_term, Kind, Position, Row, VehicleAt, VehicleTerm};
use ctp::model::scenario::Scenario;
use ctp::pipeline::{solve, SolveOptions, SolveReport};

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
            let (dx, dy) = ((x - cx) / width, (y - cy) / width);
            h += (-(dx * dx + dy * dy) * 0.5).exp() * height;
        }
        h
    }
}

/// The term: clearance above the terrain, at every time.
#[derive(Clone, Debug)]
pub struct Clearance {
    /// The terrain.
    pub terrain: Terrain,
    /// Minimum clearance, m.
    pub min_m: f64,
}

impl VehicleTerm for Clearance {
    type Inputs = Position; // reads the position only: 3 linear inputs
    fn name(&self) -> &str {
        "clearance"
    }
    fn kind(&self) -> Kind {
        Kind::Path
    }
    fn rows(&self, _j: usize) -> Vec<Row> {
        vec![Row::at_least("clearance", self.min_m)
            .scale(1000.0)
            .unit("m")] // scaled in km
    }
    fn eval<S: Scalar>(&self, _j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        out.set(0, s.pos[2] - self.terrain.height(s.pos[0], s.pos[1]));
    }
}

/// A 2.6 km hill 1.5 km short of UCAV1's release point: the descent to the
/// 2 km release altitude must clear it by 300 m.
pub fn clearance() -> Clearance {
    Clearance {
        terrain: Terrain {
            hills: vec![[4300.0, 27500.0, 2600.0, 1500.0]],
        },
        min_m: 300.0,
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args
        .next()
        .unwrap_or_else(|| "scenarios/scenario1.json".into());
    let solver = args.next().unwrap_or_else(|| "sqp".into());
    let r = run(&path, &solver)?;
    println!("{}", r.verdict());
    Ok(())
}

/// The example on the scenario at `path` with backend `solver`: the term's
/// derivatives against finite differences, then the full pipeline; fails
/// unless the run succeeds and the clearance holds on a fine grid.
pub fn run(path: &str, solver: &str) -> Result<SolveReport, Box<dyn std::error::Error>> {
    let scenario = Scenario::load(path)?;
    let term = vehicle_term(clearance());
    // the term's exact derivatives agree with finite differences
    let knots = ctp::model::bspline::Knots::new(20);
    let x: Vec<f64> = (0..13)
        .map(|i| [4.0, 26.0, 2.5][i % 3] + 0.1 * i as f64)
        .collect();
    let k = term.flat_kernel(
        0,
        knots.basis_at(0.4),
        0.4,
        9.81,
        1.0,
        std::array::from_fn(|i| i),
    );
    let rep = check_term(&*k, &x, &[1.0]);
    println!(
        "derivative check: Jacobian {:.1e}, Hessian {:.1e}",
        rep.jacobian, rep.hessian
    );
    assert!(
        rep.max() < 1e-6 && !rep.non_finite,
        "derivative mismatch: {rep:?}"
    );

    let mut opts = SolveOptions {
        solver: solver.into(),
        ..SolveOptions::default()
    };
    opts.terms.vehicle.push(term);
    let r = solve(&scenario, &opts)?;
    let c = clearance();
    let lowest = r
        .trajectories
        .iter()
        .flat_map(|t| (0..=4000).map(move |i| t.spline.eval(i as f64 / 4000.0).p))
        .map(|p| p[2] - c.terrain.height(p[0], p[1]))
        .fold(f64::INFINITY, f64::min);
    println!(
        "{solver}: {}, {} iterations, J = {:.6}, lowest clearance on a 4000-point grid {lowest:.2} m",
        r.verdict(),
        r.iterations(),
        r.check.objective
    );
    if !r.success() {
        return Err(format!("{solver}: {}", r.verdict()).into());
    }
    if lowest < 300.0 - 0.01 {
        return Err(format!("{solver}: clearance {lowest:.2} m < 300 m between points").into());
    }
    if lowest > 310.0 {
        return Err(
            format!("{solver}: the terrain should bind (lowest clearance {lowest:.1} m)").into(),
        );
    }
    Ok(r)
}
