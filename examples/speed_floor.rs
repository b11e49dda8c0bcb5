//! Worked example: an altitude-dependent speed floor, `v >= 150 + 0.02 h`
//! (m/s, h in m), at all times. With v_max = 300 m/s it caps the altitude
//! at 7500 m: the optimum no longer climbs to the 8 km ceiling.
//!
//! Run: `cargo run --release --example speed_floor [scenario.json] [sqp|ipopt|alm]`

use ctp::autodiff::{Out, Scalar};
use ctp::model::declare::{vehicle_term, Kind, Row, VehicleAt, VehicleTerm, Velocity};
use ctp::model::scenario::Scenario;
use ctp::pipeline::{solve, SolveOptions, SolveReport};

/// `v - (150 + 0.02 h) >= 0`.
#[derive(Clone, Debug)]
pub struct SpeedFloor;

impl VehicleTerm for SpeedFloor {
    type Inputs = Velocity; // position, velocity, T: 7 linear inputs
    fn name(&self) -> &str {
        "speed_floor"
    }
    fn kind(&self) -> Kind {
        Kind::Path
    }
    fn rows(&self, _j: usize) -> Vec<Row> {
        vec![Row::at_least("speed_floor", 0.0).scale(100.0).unit("m/s")]
    }
    fn eval<S: Scalar>(&self, _j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        out.set(0, s.v - (s.pos[2] * 0.02 + 150.0));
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

/// Solve with the speed floor; fails unless the run succeeds and the
/// altitude stays at or below 7500 m on a fine grid.
pub fn run(path: &str, solver: &str) -> Result<SolveReport, Box<dyn std::error::Error>> {
    let scenario = Scenario::load(path)?;
    let mut opts = SolveOptions {
        solver: solver.into(),
        ..SolveOptions::default()
    };
    opts.terms.vehicle.push(vehicle_term(SpeedFloor));
    let r = solve(&scenario, &opts)?;
    let top = r
        .trajectories
        .iter()
        .flat_map(|t| (0..=4000).map(move |i| t.spline.eval(i as f64 / 4000.0).p[2]))
        .fold(f64::NEG_INFINITY, f64::max);
    println!(
        "{solver}: {}, {} iterations, J = {:.6}, highest altitude {top:.1} m",
        r.verdict(),
        r.iterations(),
        r.check.objective
    );
    if !r.success() {
        return Err(format!("{solver}: {}", r.verdict()).into());
    }
    if top > 7500.0 + 0.1 {
        return Err(format!("{solver}: altitude {top:.1} m above 7500 m").into());
    }
    Ok(r)
}
