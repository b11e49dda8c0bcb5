//! Expression terms ([`crate::model::expr`]) against the same terms written
//! in Rust as `VehicleTerm`s: the evaluation time of the flat
//! transcription's kernel (Jacobian and Hessian, the solver's
//! per-iteration work), for `ctp bench` and `examples/expr_speed.rs`.

use crate::autodiff::{Out, Scalar};
use crate::model::bspline::Knots;
use crate::model::declare::{
    vehicle_term, DynVehicleTerm, Kind, Motion, Row, VehicleAt, VehicleTerm, Velocity,
};
use crate::model::expr::{compile_spec, declare_compiled, TermHandle, TermKind, TermSpec};
use std::hint::black_box;
use std::sync::Arc;
use std::time::Instant;

/// `v - (150 + 0.02 h) >= 0` in Rust.
struct SpeedFloor;
impl VehicleTerm for SpeedFloor {
    type Inputs = Velocity;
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

/// `0.01 (A^2 + B^2)` in Rust.
struct Load;
impl VehicleTerm for Load {
    type Inputs = Motion;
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
        out.set(0, (s.a * s.a + s.b * s.b) * 0.01);
    }
}

/// A rich expression and its hand-written Rust twin (same operations).
/// A term using many functions.
const RICH: &str = "sqrt(vx^2 + vy^2)*cos(gamma) + exp(-h/1000) + atan2(vy, vx) + A^3 + t/T";
/// [`RICH`] in Rust.
struct Rich;
impl VehicleTerm for Rich {
    type Inputs = crate::model::declare::Full;
    fn name(&self) -> &str {
        "rich"
    }
    fn kind(&self) -> Kind {
        Kind::Path
    }
    fn rows(&self, _j: usize) -> Vec<Row> {
        vec![Row::at_least("rich", 0.0)]
    }
    fn eval<S: Scalar>(&self, _j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        let v = (s.vel[0].powi(2) + s.vel[1].powi(2)).sqrt() * s.gamma.cos()
            + (-s.pos[2] / 1000.0).exp()
            + crate::model::declare::smooth_atan2(s.vel[1], s.vel[0])
            + s.a.powi(3)
            + s.t / s.duration;
        out.set(0, v);
    }
}

/// An expression term as a declared term.
fn expr_term(spec: &TermSpec) -> Arc<dyn DynVehicleTerm> {
    let c = compile_spec(spec, &["UCAV1"], 9.81).unwrap_or_else(|e| panic!("{e}"));
    match declare_compiled(c) {
        TermHandle::Vehicle(t) => t,
        TermHandle::Pair(_) => unreachable!(),
    }
}

/// Nanoseconds per (Jacobian + Hessian) of the flat kernel of `t`.
/// ns per flat-kernel Jacobian + Hessian of `t`, best of 5 x `iters`.
fn time(t: &Arc<dyn DynVehicleTerm>, iters: usize) -> f64 {
    let tau = 0.37;
    let k = t.flat_kernel(
        0,
        Knots::new(8).basis_at(tau),
        tau,
        9.81,
        1.0,
        std::array::from_fn(|i| i),
    );
    let mut x = [0.0; 13];
    for i in 0..4 {
        let fi = i as f64 + 2.0;
        x[3 * i] = 3.0 * fi + 0.4 * (0.9 * fi).sin();
        x[3 * i + 1] = 1.0 + 0.8 * (0.7 * fi).cos() + 0.3 * fi;
        x[3 * i + 2] = 2.0 + 0.15 * fi + 0.05 * fi * fi;
    }
    x[12] = 1.3;
    let n = k.vars().len();
    let (mut v, mut j, mut h) = ([0.0; 1], vec![0.0; n], vec![0.0; n * (n + 1) / 2]);
    let mut run = |reps: usize| {
        let start = Instant::now();
        for _ in 0..reps {
            k.jacobian(black_box(&x), &mut v, &mut j);
            k.hessian_add(black_box(&x), &[1.0], &mut h);
        }
        black_box((&v, &j, &h));
        start.elapsed().as_secs_f64() * 1e9 / reps as f64
    };
    run(iters / 10 + 1);
    // best of 5 against the noise of a shared machine
    (0..5).map(|_| run(iters)).fold(f64::INFINITY, f64::min)
}

/// One term: expression and Rust evaluation times.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExprRow {
    /// Term.
    pub term: String,
    /// The expression.
    pub expr: String,
    /// ns per Jacobian + Hessian, expression term.
    pub expr_ns: f64,
    /// ns per Jacobian + Hessian, the Rust term.
    pub rust_ns: f64,
}

/// The speed floor, the load cost and a term of many functions, each as
/// an expression and in Rust (best of 5 x `iters` evaluations).
pub fn rows(iters: usize) -> Vec<ExprRow> {
    let floor = TermSpec::path("speed_floor", "v - (150 + 0.02*h)", Some(0.0), None, "m/s");
    let load = TermSpec::cost("load", TermKind::RunningCost, "n_h^2", 0.01);
    let rich = TermSpec::path("rich", RICH, Some(0.0), None, "");
    [
        (floor, vehicle_term(SpeedFloor)),
        (load, vehicle_term(Load)),
        (rich, vehicle_term(Rich)),
    ]
    .into_iter()
    .map(|(spec, r)| {
        let e = expr_term(&spec);
        ExprRow {
            term: spec.name.clone(),
            expr: spec.expr.clone(),
            expr_ns: time(&e, iters),
            rust_ns: time(&r, iters),
        }
    })
    .collect()
}
