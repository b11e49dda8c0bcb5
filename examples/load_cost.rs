//! Worked example: a new cost, declared once: the integrated squared normal
//! load, `0.01 * integral_0^1 n_h^2 dtau` per aircraft (written as
//! `A^2 + B^2`, smooth also at zero g).
//!
//! Run: `cargo run --release --example load_cost [scenario.json] [sqp|ipopt|alm]`

use ctp::autodiff::{Out, Scalar};
use ctp::model::declare::{vehicle_term, Full, Kind, Row, VehicleAt, VehicleTerm};
use ctp::model::scenario::Scenario;
use ctp::pipeline::{solve, SolveOptions, SolveReport};

/// `w n_h^2`, integrated over the mission (trapezoid rule on the
/// collocation grid, by the framework).
#[derive(Clone, Debug)]
pub struct LoadCost {
    /// Weight.
    pub weight: f64,
}

impl VehicleTerm for LoadCost {
    type Inputs = Full; // needs the accelerations
    fn name(&self) -> &str {
        "load"
    }
    fn kind(&self) -> Kind {
        Kind::RunningCost
    }
    fn rows(&self, _j: usize) -> Vec<Row> {
        vec![Row::cost("load")]
    }
    fn eval<S: Scalar>(&self, _j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        out.set(0, (s.a * s.a + s.b * s.b) * self.weight);
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args
        .next()
        .unwrap_or_else(|| "scenarios/scenario1.json".into());
    let solver = args.next().unwrap_or_else(|| "sqp".into());
    run(&path, &solver)?;
    Ok(())
}

/// Solve with the load cost; fails unless the run succeeds and the check's
/// objective breakdown has the cost.
pub fn run(path: &str, solver: &str) -> Result<SolveReport, Box<dyn std::error::Error>> {
    let scenario = Scenario::load(path)?;
    let mut opts = SolveOptions {
        solver: solver.into(),
        ..SolveOptions::default()
    };
    opts.terms
        .vehicle
        .push(vehicle_term(LoadCost { weight: 0.01 }));
    let r = solve(&scenario, &opts)?;
    let load = load_of(&r);
    println!(
        "{solver}: {}, {} iterations, J = {:.6} (load {load:.6})",
        r.verdict(),
        r.iterations(),
        r.check.objective
    );
    if !r.success() {
        return Err(format!("{solver}: {}", r.verdict()).into());
    }
    if !(load > 0.0 && load < r.check.objective) {
        return Err(format!("{solver}: load cost {load} not in the objective").into());
    }
    Ok(r)
}

/// The load cost's part of the objective (all aircraft), from the check.
pub fn load_of(r: &SolveReport) -> f64 {
    r.check
        .objective_terms
        .iter()
        .filter(|c| c.term == "load")
        .map(|c| c.value)
        .sum()
}
