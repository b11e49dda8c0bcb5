//! Worked example: a pairwise term. Two aircraft that come close
//! horizontally must be separated vertically: outside the ellipsoid
//! `(d_xy / 1500 m)^2 + (d_h / 300 m)^2 >= 1` around each other, at every
//! common true time. On `scenarios/crossing.json` the two straight paths
//! cross; the built-in separation (a 500 m sphere) alone lets them pass
//! 500 m apart at the same altitude.
//!
//! The row is written squared, so it is smooth everywhere (also at zero
//! distance); `reach` says that a pair farther apart than the ellipsoid's
//! largest semi-axis cannot make it active, so the framework screens the
//! pair's rows like the built-in separation.
//!
//! Run: `cargo run --release --example vertical_separation [scenario.json] [sqp|ipopt|alm]`

use ctp::autodiff::{Out, Scalar};
use ctp::model::declare::{pair_term, PairTerm, Row, VehicleAt};
use ctp::model::scenario::Scenario;
use ctp::pipeline::{solve, SolveOptions, SolveReport};

/// `(d_xy / horizontal)^2 + (d_h / vertical)^2 - 1 >= 0` for every pair.
#[derive(Clone, Debug)]
pub struct VerticalSeparation {
    /// Horizontal semi-axis, m.
    pub horizontal: f64,
    /// Vertical semi-axis, m.
    pub vertical: f64,
}

impl VerticalSeparation {
    /// The row's value at two positions, in `f64` (for checking a result).
    pub fn margin(&self, a: [f64; 3], b: [f64; 3]) -> f64 {
        let (dx, dy, dh) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
        (dx * dx + dy * dy) / self.horizontal.powi(2) + dh * dh / self.vertical.powi(2) - 1.0
    }
}

impl PairTerm for VerticalSeparation {
    fn name(&self) -> &str {
        "vertical_separation"
    }
    fn rows(&self, _j: usize, _k: usize) -> Vec<Row> {
        // dimensionless, of order 1 where it binds
        vec![Row::at_least("vertical_separation", 0.0)]
    }
    fn reach(&self) -> f64 {
        self.horizontal.max(self.vertical)
    }
    fn eval<S: Scalar>(&self, a: &VehicleAt<S>, b: &VehicleAt<S>, out: &mut Out<'_, S>) {
        // a pairwise term reads positions and t; the other fields are NaN
        let d: [S; 3] = std::array::from_fn(|c| a.pos[c] - b.pos[c]);
        let (h2, v2) = (self.horizontal.powi(2), self.vertical.powi(2));
        out.set(0, (d[0] * d[0] + d[1] * d[1]) / h2 + d[2] * d[2] / v2 - 1.0);
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args
        .next()
        .unwrap_or_else(|| "scenarios/crossing.json".into());
    let solver = args.next().unwrap_or_else(|| "sqp".into());
    run(&path, &solver)?;
    Ok(())
}

/// Solve with the term; fails unless the run succeeds and the smallest
/// margin over 4000 common times is non-negative (to the check's
/// tolerance).
pub fn run(path: &str, solver: &str) -> Result<SolveReport, Box<dyn std::error::Error>> {
    let term = VerticalSeparation {
        horizontal: 1500.0,
        vertical: 300.0,
    };
    let scenario = Scenario::load(path)?;
    let mut opts = SolveOptions {
        solver: solver.into(),
        ..SolveOptions::default()
    };
    opts.terms.pair.push(pair_term(term.clone()));
    let r = solve(&scenario, &opts)?;
    let (a, b) = (&r.trajectories[0], &r.trajectories[1]);
    let t_end = a.duration.min(b.duration);
    let worst = (0..=4000)
        .map(|i| {
            let t = t_end * i as f64 / 4000.0;
            let pa = a.spline.eval(t / a.duration).p;
            let pb = b.spline.eval(t / b.duration).p;
            term.margin(pa, pb)
        })
        .fold(f64::INFINITY, f64::min);
    println!(
        "{solver}: {}, {} iterations, J = {:.6}, smallest margin {worst:.2e}",
        r.verdict(),
        r.iterations(),
        r.check.objective
    );
    if !r.success() {
        return Err(format!("{solver}: {}", r.verdict()).into());
    }
    if worst < -1e-5 {
        return Err(format!("{solver}: margin {worst:.3e} below zero").into());
    }
    Ok(r)
}
