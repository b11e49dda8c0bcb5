//! Terms declared once, against the aircraft's state.
//!
//! A cost or constraint of the mission is **one declaration**: a function
//! generic over the scalar that reads one aircraft's state
//! ([`VehicleAt`], SI units) — or two aircraft's at a common true time
//! ([`PairTerm`]) — and states its rows with bounds in SI units
//! ([`Row`]). From that one declaration the framework derives
//!
//! * the flat transcription (Problem 4): rows at the collocation and
//!   refinement points, differentiated through the few linear inputs the
//!   term declares ([`InputSet`]), scaled and named
//!   `{vehicle}.{row}[{where}]`;
//! * the direct-collocation transcription of Problem 2: the same rows at
//!   the nodes, from the node states and controls;
//! * the fine-grid check (`ctp check`, [`crate::verify`]) and refinement:
//!   the same rows evaluated in `f64` on the trajectories;
//! * the objective breakdown (costs by term and vehicle).
//!
//! Every term of MODEL.md is such a declaration ([`crate::builtin`]); user
//! terms are the same ([`crate::expr`] compiles expressions into them).
//!
//! ## Kinds
//! [`Kind::Path`] rows hold at every time (collocation points, then the 20x
//! fine grid); [`Kind::Initial`] at tau = 0; [`Kind::Terminal`] at tau = 1;
//! [`Kind::RunningCost`] adds `weight * integral_0^1 f dtau` (the mean of
//! `f` over the mission, trapezoid rule on the collocation grid);
//! [`Kind::TerminalCost`] adds `f` at tau = 1; [`Kind::DurationCost`] adds
//! `f(T)`. Pairwise rows ([`PairTerm`]) hold at common true times of every
//! pair; mission-wide rows ([`DurationsTerm`]) read two durations.
//!
//! ## Inputs
//! The framework gives a term only the inputs it declares; the other fields
//! of [`VehicleAt`] are NaN (so a term that reads more than it declares
//! fails loudly, never silently). Declaring fewer inputs makes the term
//! cheaper: a Hessian costs `(K/13)^2` of a plain 13-variable term's, for
//! `K` the number of linear inputs of its [`InputSet`].

use crate::bspline::{BasisAt, Knots, SplinePoint};
use crate::flatness::{flat_state, FlatState};
pub use crate::geometry::smooth_atan2;
use crate::scaling::{KM, TIME};
use crate::terms::spline_inputs;
use ctp_autodiff::num_dual::Dual2SVec64;
use ctp_autodiff::{
    second_order, Kernel, LinearBlock, LinearTerm, Out, RowSpec, Scalar, SecondOrder, Term,
    TermBlock,
};
use std::sync::Arc;

/// One aircraft's state and controls at one instant, SI units.
///
/// `vel` and `acc` are true-time derivatives of the position; `a` and `b`
/// are the smooth forms `n_h cos(mu)` and `n_h sin(mu)` (MODEL.md, bank
/// limits); [`VehicleAt::n_h`] `= sqrt(a^2 + b^2)` and [`VehicleAt::mu`]
/// `= atan2(b, a)` are computed on demand and are not smooth at zero g:
/// constrain `a`, `b` or `a^2 + b^2` instead where zero g can occur.
#[derive(Clone, Copy, Debug)]
pub struct VehicleAt<S> {
    /// True time t = tau T, s.
    pub t: S,
    /// Duration T of the mission of this aircraft, s.
    pub duration: S,
    /// Virtual time tau in [0, 1] (a constant of the point; for the later
    /// aircraft of a pairwise term only its real part).
    pub tau: f64,
    /// Position (x east, y north, h up), m.
    pub pos: [S; 3],
    /// Velocity, m/s.
    pub vel: [S; 3],
    /// Acceleration, m/s^2.
    pub acc: [S; 3],
    /// Speed v, m/s.
    pub v: S,
    /// Flight-path angle gamma, rad.
    pub gamma: S,
    /// Heading psi from +x towards +y, rad.
    pub psi: S,
    /// Longitudinal load factor n_x.
    pub n_x: S,
    /// `n_h cos(mu)`.
    pub a: S,
    /// `n_h sin(mu)`.
    pub b: S,
}

impl<S: Scalar> VehicleAt<S> {
    /// Every field NaN: the start of a masked state.
    pub fn nan(tau: f64) -> Self {
        let n = S::from(f64::NAN);
        Self {
            t: n,
            duration: n,
            tau,
            pos: [n; 3],
            vel: [n; 3],
            acc: [n; 3],
            v: n,
            gamma: n,
            psi: n,
            n_x: n,
            a: n,
            b: n,
        }
    }

    /// The full state from the flat outputs: `pt` holds rho and its
    /// tau-derivatives (m), `t_dur` the duration (s).
    pub fn from_flat(pt: &SplinePoint<S>, t_dur: S, tau: f64, g: f64) -> Self {
        let st = flat_state(pt, t_dur, g);
        Self::from_parts(&st, pt, t_dur, tau)
    }

    fn from_parts(st: &FlatState<S>, pt: &SplinePoint<S>, t_dur: S, tau: f64) -> Self {
        let inv = t_dur.recip();
        let inv2 = inv * inv;
        Self {
            t: t_dur * tau,
            duration: t_dur,
            tau,
            pos: pt.p,
            vel: pt.d1.map(|d| d * inv),
            acc: pt.d2.map(|d| d * inv2),
            v: st.v,
            gamma: st.gamma,
            psi: st.psi,
            n_x: st.n_x,
            a: st.a,
            b: st.b,
        }
    }

    /// The state at a collocation node: states `(x, y, h, v, gamma, psi)`
    /// and controls `(A, n_x, B)` in SI units, duration `t_dur` (s).
    pub fn from_node(x: &[S; 6], u: &[S; 3], t_dur: S, tau: f64, g: f64) -> Self {
        let [px, py, ph, v, gamma, psi] = *x;
        let [a, n_x, b] = *u;
        let (cg, sg) = (gamma.cos(), gamma.sin());
        let (cp, sp) = (psi.cos(), psi.sin());
        let dir = [cg * cp, cg * sp, sg];
        // eqs (14)-(15): vdot, gammadot, psidot
        let vd = (n_x - sg) * g;
        let gd = (a - cg) * g / v;
        let pd = b * g / (v * cg);
        let d_gamma = [-sg * cp, -sg * sp, cg];
        let d_psi = [-cg * sp, cg * cp, S::from(0.0)];
        Self {
            t: t_dur * tau,
            duration: t_dur,
            tau,
            pos: [px, py, ph],
            vel: dir.map(|d| d * v),
            acc: std::array::from_fn(|k| dir[k] * vd + (d_gamma[k] * gd + d_psi[k] * pd) * v),
            v,
            gamma,
            psi,
            n_x,
            a,
            b,
        }
    }

    /// Bank angle `mu = atan2(b, a)`, rad (not smooth at zero g).
    pub fn mu(&self) -> S {
        smooth_atan2(self.b, self.a)
    }

    /// Normal load factor `n_h = sqrt(a^2 + b^2)` (not smooth at zero g;
    /// `a^2 + b^2` is).
    pub fn n_h(&self) -> S {
        (self.a * self.a + self.b * self.b).sqrt()
    }

    /// Keep only the fields an input set provides (the rest NaN).
    pub fn masked(mut self, inputs: Inputs) -> Self {
        self.mask(inputs);
        self
    }

    /// Set the fields an input set does not provide to NaN, in place.
    pub fn mask(&mut self, inputs: Inputs) {
        let n = S::from(f64::NAN);
        if !inputs.position_xy {
            self.pos[0] = n;
            self.pos[1] = n;
        }
        if !inputs.position_h {
            self.pos[2] = n;
        }
        if !inputs.duration {
            self.t = n;
            self.duration = n;
        }
        if !inputs.velocity {
            self.vel = [n; 3];
            self.v = n;
            self.gamma = n;
            self.psi = n;
        }
        if !inputs.acceleration {
            self.acc = [n; 3];
            self.n_x = n;
            self.a = n;
            self.b = n;
        }
    }
}

/// Which parts of the state a term reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Inputs {
    /// x and y.
    pub position_xy: bool,
    /// h.
    pub position_h: bool,
    /// t and T.
    pub duration: bool,
    /// vel, v, gamma, psi (implies T in the flat transcription).
    pub velocity: bool,
    /// acc, n_x, a, b (and so mu and n_h; implies velocity and T).
    pub acceleration: bool,
}

/// A set of inputs as a type: the flat transcription's fast path needs the
/// number of linear inputs `K` at compile time. Implemented by
/// [`Position`], [`PositionTime`], [`Velocity`], [`Motion`], [`Full`] and
/// [`Duration`].
pub trait InputSet: Send + Sync + 'static {
    /// The inputs.
    const INPUTS: Inputs;
    /// Kernel of the flat transcription for point term `term` of vehicle
    /// `j` at `tau` (basis there), reading the four control points there
    /// (`vars[..12]`) and T (`vars[12]`).
    #[allow(clippy::too_many_arguments)]
    fn flat_kernel<T: VehicleTerm<Inputs = Self>>(
        term: Arc<T>,
        j: usize,
        basis: BasisAt,
        tau: f64,
        g: f64,
        factor: f64,
        vars: [usize; 13],
    ) -> Box<dyn Kernel>;
}

/// Position only (3 linear inputs of 12 control-point variables).
pub struct Position;
/// Position, t and T (4 inputs of 13).
pub struct PositionTime;
/// Position, velocity and T (7 inputs of 13): speed, angles, heading.
pub struct Velocity;
/// Altitude, velocity, acceleration and T, not the horizontal position
/// (8 inputs of 13): the flight envelope.
pub struct Motion;
/// Everything (10 inputs of 13).
pub struct Full;

const ALL: Inputs = Inputs {
    position_xy: true,
    position_h: true,
    duration: true,
    velocity: true,
    acceleration: true,
};

/// A declared point term at one point of the flat transcription, as a
/// [`LinearTerm`] of its 13 variables (12 control-point coordinates, T)
/// through `K` inputs: `sel` picks which of the 10 full inputs
/// `[p (3), rho' (3), rho'' (3), T]` are the term's.
struct FlatAt<T, const K: usize> {
    term: Arc<T>,
    j: usize,
    tau: f64,
    g: f64,
    basis: BasisAt,
    sel: [usize; K],
    scales: Arc<[f64]>,
}

impl<T: VehicleTerm, const K: usize> FlatAt<T, K> {
    fn full<S: Scalar>(&self, u: &[S; K]) -> [S; 10] {
        let mut f = [S::from(0.0); 10];
        for (k, &s) in self.sel.iter().enumerate() {
            f[s] = u[k];
        }
        f
    }
}

impl<T: VehicleTerm, const K: usize> LinearTerm<13, K> for FlatAt<T, K> {
    fn outputs(&self) -> usize {
        self.scales.len()
    }
    fn inputs(&self) -> [[f64; 13]; K] {
        let full: [[f64; 13]; 10] = spline_inputs(&self.basis.n);
        std::array::from_fn(|k| full[self.sel[k]])
    }
    fn eval<S: Scalar>(&self, u: &[S; K], out: &mut Out<'_, S>) {
        let f = self.full(u);
        let inputs = T::Inputs::INPUTS;
        let t_dur = f[9] * TIME;
        let pt = SplinePoint {
            p: [f[0], f[1], f[2]],
            d1: [f[3], f[4], f[5]],
            d2: [f[6], f[7], f[8]],
        };
        let mut state = if inputs.velocity || inputs.acceleration {
            VehicleAt::from_flat(&pt, t_dur, self.tau, self.g)
        } else {
            let mut s = VehicleAt::nan(self.tau);
            s.pos = pt.p;
            s.t = t_dur * self.tau;
            s.duration = t_dur;
            s
        };
        state.mask(inputs);
        scaled(&self.scales, out, |o| self.term.eval(self.j, &state, o));
    }
}

macro_rules! input_set {
    ($ty:ident, $k:literal, [$($sel:literal),*], $inputs:expr) => {
        impl InputSet for $ty {
            const INPUTS: Inputs = $inputs;
            fn flat_kernel<T: VehicleTerm<Inputs = Self>>(
                term: Arc<T>,
                j: usize,
                basis: BasisAt,
                tau: f64,
                g: f64,
                factor: f64,
                vars: [usize; 13],
            ) -> Box<dyn Kernel> {
                let scales = scales_of(&*term, j, factor);
                let at = FlatAt::<T, $k> { term, j, tau, g, basis, sel: [$($sel),*], scales };
                Box::new(LinearBlock::new(at, vars))
            }
        }
    };
}

input_set!(
    PositionTime,
    4,
    [0, 1, 2, 9],
    Inputs {
        position_xy: true,
        position_h: true,
        duration: true,
        velocity: false,
        acceleration: false
    }
);
input_set!(
    Velocity,
    7,
    [0, 1, 2, 3, 4, 5, 9],
    Inputs {
        position_xy: true,
        position_h: true,
        duration: true,
        velocity: true,
        acceleration: false
    }
);
input_set!(
    Motion,
    8,
    [3, 4, 5, 6, 7, 8, 9, 2],
    Inputs {
        position_xy: false,
        position_h: true,
        duration: true,
        velocity: true,
        acceleration: true
    }
);
input_set!(Full, 10, [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], ALL);

/// Position only: the kernel reads the 12 control-point variables (not T).
struct FlatPos<T> {
    term: Arc<T>,
    j: usize,
    tau: f64,
    basis: BasisAt,
    scales: Arc<[f64]>,
}

impl<T: VehicleTerm> LinearTerm<12, 3> for FlatPos<T> {
    fn outputs(&self) -> usize {
        self.scales.len()
    }
    fn inputs(&self) -> [[f64; 12]; 3] {
        spline_inputs(&self.basis.n)
    }
    fn eval<S: Scalar>(&self, u: &[S; 3], out: &mut Out<'_, S>) {
        let mut s = VehicleAt::nan(self.tau);
        s.pos = *u;
        scaled(&self.scales, out, |o| self.term.eval(self.j, &s, o));
    }
}

impl InputSet for Position {
    const INPUTS: Inputs = Inputs {
        position_xy: true,
        position_h: true,
        duration: false,
        velocity: false,
        acceleration: false,
    };
    fn flat_kernel<T: VehicleTerm<Inputs = Self>>(
        term: Arc<T>,
        j: usize,
        basis: BasisAt,
        tau: f64,
        _g: f64,
        factor: f64,
        vars: [usize; 13],
    ) -> Box<dyn Kernel> {
        let scales = scales_of(&*term, j, factor);
        let at = FlatPos {
            term,
            j,
            tau,
            basis,
            scales,
        };
        let v12: [usize; 12] = std::array::from_fn(|k| vars[k]);
        Box::new(LinearBlock::new(at, v12))
    }
}

/// Run `eval` (a declared term writing its rows in SI units) into `out` as
/// the NLP's scaled rows: row `i` divided by `scales[i]`.
#[inline]
fn scaled<S: Scalar>(scales: &[f64], out: &mut Out<'_, S>, eval: impl FnOnce(&mut Out<'_, S>)) {
    let mut sink = |i: usize, v: S| out.set(i, v / scales[i]);
    eval(&mut Out::new(&mut sink));
}

/// The scales of a term's rows for vehicle `j`, read once per kernel.
/// `factor` multiplies every row (the trapezoid weight of a running cost;
/// 1 otherwise).
fn scales_of<T: VehicleTerm>(term: &T, j: usize, factor: f64) -> Arc<[f64]> {
    term.rows(j).iter().map(|r| r.scale / factor).collect()
}

/// The duration only (1 input, the variable T): duration costs.
pub struct Duration;

struct FlatDur<T> {
    term: Arc<T>,
    j: usize,
    scales: Arc<[f64]>,
}

impl<T: VehicleTerm> Term<1> for FlatDur<T> {
    fn outputs(&self) -> usize {
        self.scales.len()
    }
    fn eval<S: Scalar>(&self, x: &[S; 1], out: &mut Out<'_, S>) {
        let mut s = VehicleAt::nan(1.0);
        s.duration = x[0] * TIME;
        s.t = s.duration;
        scaled(&self.scales, out, |o| self.term.eval(self.j, &s, o));
    }
}

impl InputSet for Duration {
    const INPUTS: Inputs = Inputs {
        position_xy: false,
        position_h: false,
        duration: true,
        velocity: false,
        acceleration: false,
    };
    fn flat_kernel<T: VehicleTerm<Inputs = Self>>(
        term: Arc<T>,
        j: usize,
        _basis: BasisAt,
        _tau: f64,
        _g: f64,
        factor: f64,
        vars: [usize; 13],
    ) -> Box<dyn Kernel> {
        let scales = scales_of(&*term, j, factor);
        Box::new(TermBlock::new(FlatDur { term, j, scales }, [vars[12]]))
    }
}

/// Where a term's rows hold, or what it costs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kind {
    /// At every time (collocation points, refinement points, fine grid).
    Path,
    /// At tau = 0.
    Initial,
    /// At tau = 1.
    Terminal,
    /// Cost `integral_0^1 f dtau` (trapezoid on the collocation grid).
    RunningCost,
    /// Cost `f` at tau = 1.
    TerminalCost,
    /// Cost `f(T)` (reads the duration only).
    DurationCost,
}

impl Kind {
    /// A cost (one row, no bounds) rather than constraint rows.
    pub fn is_cost(self) -> bool {
        matches!(
            self,
            Kind::RunningCost | Kind::TerminalCost | Kind::DurationCost
        )
    }
    /// Name in files and messages.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Path => "path",
            Kind::Initial => "initial",
            Kind::Terminal => "terminal",
            Kind::RunningCost => "running_cost",
            Kind::TerminalCost => "terminal_cost",
            Kind::DurationCost => "duration_cost",
        }
    }
}

/// One row of a declared term, in SI units: `lo <= value <= hi`. The NLP
/// sees `value / scale` within `[lo / scale, hi / scale]`; `unit` names
/// the SI unit for people (`m`, `m/s`, `rad`, `g`, ...).
///
/// Rows are built from named parts, so a bound cannot be taken for a
/// scale: a constructor says which bounds the row has, and
/// [`Row::scale`] and [`Row::unit`] (default 1 and no unit) say the rest.
///
/// ```
/// use ctp_model::declare::Row;
///
/// // v >= 0 m/s, seen by the NLP in units of 100 m/s
/// let r = Row::at_least("speed_floor", 0.0).scale(100.0).unit("m/s");
/// assert_eq!((r.lo, r.hi, r.scale, r.unit), (0.0, f64::INFINITY, 100.0, "m/s"));
/// // 50 m/s below the floor is half a scaled unit of violation
/// assert_eq!(r.violation(-50.0), 0.5);
///
/// let band = Row::between("h", 500.0, 8000.0).scale(1000.0).unit("m");
/// assert_eq!(band.violation(9000.0), 1.0);
/// assert_eq!(Row::equal_to("initial.x", 3.0).hi, 3.0);
/// assert_eq!(Row::at_most("n_x", 2.0).lo, f64::NEG_INFINITY);
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Row name without vehicle and place (`v`, `threat.TH1`,
    /// `initial.x`).
    pub name: String,
    /// Lower bound, SI.
    pub lo: f64,
    /// Upper bound, SI.
    pub hi: f64,
    /// SI units per scaled unit (1000 for metres -> km).
    pub scale: f64,
    /// Unit name.
    pub unit: &'static str,
}

impl Row {
    /// `lo <= value <= hi` (scale 1, no unit until set).
    pub fn between(name: impl Into<String>, lo: f64, hi: f64) -> Self {
        Self {
            name: name.into(),
            lo,
            hi,
            scale: 1.0,
            unit: "",
        }
    }
    /// `value >= lo`.
    pub fn at_least(name: impl Into<String>, lo: f64) -> Self {
        Self::between(name, lo, f64::INFINITY)
    }
    /// `value <= hi`.
    pub fn at_most(name: impl Into<String>, hi: f64) -> Self {
        Self::between(name, f64::NEG_INFINITY, hi)
    }
    /// `value == v`.
    pub fn equal_to(name: impl Into<String>, v: f64) -> Self {
        Self::between(name, v, v)
    }
    /// A cost row (no bounds, scale 1).
    pub fn cost(name: impl Into<String>) -> Self {
        Self::between(name, f64::NEG_INFINITY, f64::INFINITY)
    }
    /// SI units per scaled unit: the NLP sees `value / scale` (1000 for a
    /// length in metres seen in km). Choose it so that the row's values
    /// are of order 1 where it matters.
    pub fn scale(mut self, scale: f64) -> Self {
        self.scale = scale;
        self
    }
    /// The SI unit, for people (reports, violations).
    pub fn unit(mut self, unit: &'static str) -> Self {
        self.unit = unit;
        self
    }
    /// Violation of a value in scaled units (0 inside, infinite for NaN).
    pub fn violation(&self, value_si: f64) -> f64 {
        if value_si.is_nan() {
            return f64::INFINITY;
        }
        ((self.lo - value_si).max(value_si - self.hi) / self.scale).max(0.0)
    }
}

/// A term over one aircraft's state: a constraint (path, initial, terminal)
/// or a cost (running, terminal, duration).
///
/// Write `eval` once, generic over the scalar, in SI units; set row `i`
/// with `out.set(i, value)` for every row of [`VehicleTerm::rows`]. For a
/// cost, set the one row to the cost's contribution (weights included);
/// the framework adds the trapezoid weights of a running cost.
pub trait VehicleTerm: Send + Sync + 'static {
    /// The inputs it reads ([`Position`], [`PositionTime`], [`Velocity`],
    /// [`Motion`], [`Full`]).
    type Inputs: InputSet;
    /// Term name (in row names of one-row terms, messages, solution files).
    fn name(&self) -> &str;
    /// Where it holds.
    fn kind(&self) -> Kind;
    /// Whether it applies to vehicle `j` (default: every vehicle).
    fn applies(&self, j: usize) -> bool {
        let _ = j;
        true
    }
    /// Its rows for vehicle `j` (a cost: exactly one, [`Row::cost`]).
    fn rows(&self, j: usize) -> Vec<Row>;
    /// The rows (SI units) at state `s` of vehicle `j`.
    fn eval<S: Scalar>(&self, j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>);
    /// For screening a path term: a lower bound (m) on how far state `s`
    /// is from making a row active (an obstacle: distance to its boundary).
    /// The flat NLP leaves the term out at points where the start is
    /// farther than the screening margin, and the pipeline re-checks after
    /// each solve (like pairwise rows); the fine-grid check always
    /// evaluates every term. Default `-inf`: always kept.
    fn screen_distance(&self, j: usize, s: &VehicleAt<f64>) -> f64 {
        let _ = (j, s);
        f64::NEG_INFINITY
    }
    /// For a certificate ([`crate::certify`]) of a path term's rows of the
    /// position alone: bounds `[lo, hi]` (SI) on each row's value over the
    /// convex hull of the four positions `hull` (m), `None` for a row it
    /// cannot bound (one that reads more than the position). Default: no
    /// row.
    fn hull_bounds(&self, j: usize, hull: &[[f64; 3]; 4]) -> Vec<Option<[f64; 2]>> {
        let _ = (j, hull);
        Vec::new()
    }
}

/// A term over two aircraft at a common true time t (pairwise: separation).
/// It reads positions and t only: `a` is vehicle `j`, `b` vehicle `k`,
/// `j < k` in the mission's order; the other fields are NaN.
pub trait PairTerm: Send + Sync + 'static {
    /// Term name.
    fn name(&self) -> &str;
    /// Whether it applies to the pair `(j, k)`, `j < k`.
    fn applies(&self, j: usize, k: usize) -> bool {
        let _ = (j, k);
        true
    }
    /// Its rows for the pair (usually one).
    fn rows(&self, j: usize, k: usize) -> Vec<Row>;
    /// A distance (m) beyond which the rows cannot be active: rows of a
    /// pair farther apart than this plus the separation margin at the start
    /// are left out of the NLP (and re-checked after each solve). `inf`
    /// keeps every row.
    fn reach(&self) -> f64 {
        f64::INFINITY
    }
    /// The rows (SI units).
    fn eval<S: Scalar>(&self, a: &VehicleAt<S>, b: &VehicleAt<S>, out: &mut Out<'_, S>);
    /// For a certificate ([`crate::certify`]) of a term of the difference
    /// of the two positions alone: bounds `[lo, hi]` (SI) on each row's
    /// value over every difference within `slack` (m) of the convex hull of
    /// the four differences `hull` (m), `None` for a row it cannot bound.
    /// Default: no row.
    fn hull_bounds(&self, hull: &[[f64; 3]; 4], slack: f64) -> Vec<Option<[f64; 2]>> {
        let _ = (hull, slack);
        Vec::new()
    }
}

/// A mission-wide term over the durations of two aircraft (timing, eq 8).
pub trait DurationsTerm: Send + Sync + 'static {
    /// Term name.
    fn name(&self) -> &str;
    /// The blocks: which two vehicles, and their rows.
    fn blocks(&self) -> Vec<([usize; 2], Vec<Row>)>;
    /// The rows of block `b` at durations `t` (s).
    fn eval<S: Scalar>(&self, block: usize, t: [S; 2], out: &mut Out<'_, S>);
    /// Every row is affine in the durations ([`Term::linear`]: no Hessian
    /// entries couple the two aircraft; the derivative checks hold the term
    /// to it).
    fn linear(&self) -> bool {
        false
    }
}

// ---------------------------------------------------------------------------
// Object-safe faces, what the transcriptions and the checker hold.

/// A [`VehicleTerm`] as the framework holds it.
pub trait DynVehicleTerm: Send + Sync {
    /// Name.
    fn name(&self) -> &str;
    /// Kind.
    fn kind(&self) -> Kind;
    /// Inputs.
    fn inputs(&self) -> Inputs;
    /// Applies to vehicle j.
    fn applies(&self, j: usize) -> bool;
    /// Rows for vehicle j.
    fn rows(&self, j: usize) -> Vec<Row>;
    /// Flat transcription kernel at `tau` (scaled rows, times `factor`).
    #[allow(clippy::too_many_arguments)]
    fn flat_kernel(
        &self,
        j: usize,
        basis: BasisAt,
        tau: f64,
        g: f64,
        factor: f64,
        vars: [usize; 13],
    ) -> Box<dyn Kernel>;
    /// Collocation kernel at a node: 9 node variables (scaled states and
    /// controls) and T (scaled), scaled rows times `factor`.
    fn node_kernel(
        &self,
        j: usize,
        tau: f64,
        g: f64,
        factor: f64,
        vars: [usize; 10],
    ) -> Box<dyn Kernel>;
    /// Rows (SI) at a full state, masked to the term's inputs.
    fn values(&self, j: usize, s: &VehicleAt<f64>, out: &mut Vec<f64>);
    /// See [`VehicleTerm::screen_distance`].
    fn screen_distance(&self, j: usize, s: &VehicleAt<f64>) -> f64;
    /// See [`VehicleTerm::hull_bounds`].
    fn hull_bounds(&self, j: usize, hull: &[[f64; 3]; 4]) -> Vec<Option<[f64; 2]>>;
}

struct Declared<T>(Arc<T>, RowCounts);

/// A term's row counts by vehicle (or pair), found on first use: `values`
/// runs per sample and per step of the continuous minima, and a term's
/// `rows` builds every row's name.
#[derive(Default)]
struct RowCounts(std::sync::RwLock<std::collections::BTreeMap<(usize, usize), usize>>);

impl RowCounts {
    fn get(&self, key: (usize, usize), count: impl FnOnce() -> usize) -> usize {
        let known = match self.0.read() {
            Ok(m) => m.get(&key).copied(),
            Err(_) => None,
        };
        known.unwrap_or_else(|| {
            let n = count();
            if let Ok(mut m) = self.0.write() {
                m.insert(key, n);
            }
            n
        })
    }
}

impl<T: VehicleTerm> DynVehicleTerm for Declared<T> {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn kind(&self) -> Kind {
        self.0.kind()
    }
    fn inputs(&self) -> Inputs {
        T::Inputs::INPUTS
    }
    fn applies(&self, j: usize) -> bool {
        self.0.applies(j)
    }
    fn rows(&self, j: usize) -> Vec<Row> {
        self.0.rows(j)
    }
    fn flat_kernel(
        &self,
        j: usize,
        basis: BasisAt,
        tau: f64,
        g: f64,
        factor: f64,
        vars: [usize; 13],
    ) -> Box<dyn Kernel> {
        T::Inputs::flat_kernel(self.0.clone(), j, basis, tau, g, factor, vars)
    }
    fn node_kernel(
        &self,
        j: usize,
        tau: f64,
        g: f64,
        factor: f64,
        vars: [usize; 10],
    ) -> Box<dyn Kernel> {
        Box::new(TermBlock::new(
            NodeAt {
                term: self.0.clone(),
                j,
                tau,
                g,
                scales: scales_of(&*self.0, j, factor),
            },
            vars,
        ))
    }
    fn screen_distance(&self, j: usize, s: &VehicleAt<f64>) -> f64 {
        self.0.screen_distance(j, s)
    }
    fn hull_bounds(&self, j: usize, hull: &[[f64; 3]; 4]) -> Vec<Option<[f64; 2]>> {
        if self.0.kind() == Kind::Path {
            self.0.hull_bounds(j, hull)
        } else {
            Vec::new()
        }
    }
    fn values(&self, j: usize, s: &VehicleAt<f64>, out: &mut Vec<f64>) {
        out.clear();
        let n = self.1.get((j, 0), || self.0.rows(j).len());
        out.resize(n, f64::NAN);
        let mut m = *s;
        m.mask(T::Inputs::INPUTS);
        let mut sink = |i: usize, v: f64| out[i] = v;
        self.0.eval(j, &m, &mut Out::new(&mut sink));
    }
}

/// Units of the collocation node variables (SI per scaled unit):
/// states `x, y, h` km, `v` 100 m/s, `gamma`, `psi` rad; controls g.
pub const NODE_SCALE: [f64; 9] = [KM, KM, KM, crate::scaling::SPEED, 1.0, 1.0, 1.0, 1.0, 1.0];

struct NodeAt<T> {
    term: Arc<T>,
    j: usize,
    tau: f64,
    g: f64,
    scales: Arc<[f64]>,
}

impl<T: VehicleTerm> Term<10> for NodeAt<T> {
    fn outputs(&self) -> usize {
        self.scales.len()
    }
    fn eval<S: Scalar>(&self, x: &[S; 10], out: &mut Out<'_, S>) {
        let st: [S; 6] = std::array::from_fn(|i| x[i] * NODE_SCALE[i]);
        let u = [x[6], x[7], x[8]];
        let mut s = VehicleAt::from_node(&st, &u, x[9] * TIME, self.tau, self.g);
        s.mask(T::Inputs::INPUTS);
        scaled(&self.scales, out, |o| self.term.eval(self.j, &s, o));
    }
}

/// Declare a vehicle term: the handle the model and the pipeline take.
pub fn vehicle_term<T: VehicleTerm>(t: T) -> Arc<dyn DynVehicleTerm> {
    Arc::new(Declared(Arc::new(t), RowCounts::default()))
}

/// A [`PairTerm`] as the framework holds it.
pub trait DynPairTerm: Send + Sync {
    /// Name.
    fn name(&self) -> &str;
    /// Applies to the pair.
    fn applies(&self, j: usize, k: usize) -> bool;
    /// Rows.
    fn rows(&self, j: usize, k: usize) -> Vec<Row>;
    /// Reach, m.
    fn reach(&self) -> f64;
    /// See [`PairTerm::hull_bounds`].
    fn hull_bounds(&self, hull: &[[f64; 3]; 4], slack: f64) -> Vec<Option<[f64; 2]>>;
    /// Flat kernel: earlier vehicle `e` at `frac`, later `l` at tau =
    /// `frac T_e / T_l` (a dual number); see [`crate::builtin`]'s
    /// separation for the variable layout.
    fn flat_kernel(&self, pair: PairPlace, vars: [usize; 32]) -> Box<dyn Kernel>;
    /// Collocation kernel (positions at nodes, the later vehicle linearly
    /// interpolated on a window of 4 nodes).
    fn node_kernel(&self, pair: NodePairPlace, vars: [usize; 17]) -> Box<dyn Kernel>;
    /// Rows (SI) at two full states (masked to positions and t).
    fn values(
        &self,
        j: usize,
        k: usize,
        a: &VehicleAt<f64>,
        b: &VehicleAt<f64>,
        out: &mut Vec<f64>,
    );
}

/// Where a pairwise row sits in the flat transcription.
#[derive(Clone, Debug)]
pub struct PairPlace {
    /// Vehicle indices `(j, k)`, `j < k`.
    pub pair: (usize, usize),
    /// Whether `j` is the earlier vehicle (the one on the fixed tau).
    pub j_early: bool,
    /// Basis of the earlier vehicle at `frac`.
    pub early: BasisAt,
    /// `t / T_early`.
    pub frac: f64,
    /// Knots of the later vehicle.
    pub late_knots: Knots,
    /// First control point of the later vehicle's 6-point window.
    pub late_first: usize,
}

/// Where a pairwise row sits in the collocation transcription.
#[derive(Clone, Copy, Debug)]
pub struct NodePairPlace {
    /// Vehicle indices `(j, k)`, `j < k`.
    pub pair: (usize, usize),
    /// Whether `j` is the earlier vehicle.
    pub j_early: bool,
    /// `n / N_c` of the earlier vehicle's node.
    pub frac: f64,
    /// Collocation intervals.
    pub n_c: usize,
    /// First node of the later vehicle's window.
    pub first: usize,
}

/// Number of control points of the later vehicle a flat pairwise row reads.
pub const SEP_WINDOW: usize = 6;

/// The knot span whose cubic a pairwise row evaluates for a later vehicle
/// at `tau`, with its window starting at control point `first`
/// ([`crate::problems::window_for`]): the true span, clamped to the
/// window's three. The row kernel and the window-miss count both use it.
pub fn window_span(knots: &Knots, first: usize, tau: f64) -> usize {
    knots.span(tau).clamp(first, first + SEP_WINDOW - 4)
}
/// Nodes of the later vehicle a collocation pairwise row reads.
pub const NODE_WINDOW: usize = 4;

struct DeclaredPair<T>(Arc<T>, RowCounts);

fn pair_states<S: Scalar>(
    p_e: [S; 3],
    t_e: S,
    p_l: [S; 3],
    t_l: S,
    frac: f64,
    tau_l: f64,
) -> (VehicleAt<S>, VehicleAt<S>) {
    let mut e = VehicleAt::nan(frac);
    e.pos = p_e;
    e.duration = t_e;
    e.t = t_e * frac;
    let mut l = VehicleAt::nan(tau_l);
    l.pos = p_l;
    l.duration = t_l;
    l.t = e.t;
    (e, l)
}

/// The later vehicle's position in a pairwise kernel, `p_late = sum_i
/// N_i(T_e, T_l) P_i`: the weights `N_i` with their derivatives in the two
/// durations, and the offsets of the points `P_i` (3 coordinates each) in
/// the kernel's inputs.
struct LatePoints<const L: usize> {
    weights: [SecondOrder<2>; L],
    offsets: [usize; L],
}

/// The weighted Hessian in a pairwise kernel's inputs `u` by a second-order
/// chain rule. A pairwise term reads 8 functions of the inputs:
/// `z = [p_early (u[0..3]), T_early (u[3]), p_late (3, km), T_late
/// (u[tl])]`, with `p_late` given by `late`. `rows` evaluates the rows at
/// `z` (dual numbers of size 8 instead of the kernel's size), and
/// `H_u = J' H_z J + sum_c (df/dp_late,c) d^2 p_late,c / du^2`
/// is added to `hu`.
fn pair_chain_hessian<const U: usize, const L: usize>(
    u: &[f64; U],
    tl: usize,
    late: &LatePoints<L>,
    w: &[f64],
    rows: impl FnOnce(&[Dual2SVec64<8>; 8], &mut Out<'_, Dual2SVec64<8>>),
    hu: &mut [[f64; U]; U],
) {
    let durations = [3, tl];
    // p_late,c: value and (T_e, T_l) derivatives.
    let mut pl = [SecondOrder::<2>::default(); 3];
    for (b, &off) in late.weights.iter().zip(&late.offsets) {
        for (c, l) in pl.iter_mut().enumerate() {
            let cp = u[off + c];
            l.value += b.value * cp;
            for a in 0..2 {
                l.grad[a] += b.grad[a] * cp;
                for e in 0..2 {
                    l.hess[a][e] += b.hess[a][e] * cp;
                }
            }
        }
    }
    let z = [
        u[0],
        u[1],
        u[2],
        u[3],
        pl[0].value,
        pl[1].value,
        pl[2].value,
        u[tl],
    ];
    let (mut gz, mut hz) = ([0.0; 8], [[0.0; 8]; 8]);
    second_order(&z, rows, |i, r| {
        let wi = w[i];
        if wi == 0.0 {
            return;
        }
        for (a, (g, hrow)) in gz.iter_mut().zip(hz.iter_mut()).enumerate() {
            *g += wi * r.grad[a];
            for (h, &v) in hrow.iter_mut().zip(&r.hess[a]) {
                *h += wi * v;
            }
        }
    });
    // J = dz/du (8 x U).
    let mut jz = [[0.0; U]; 8];
    for c in 0..3 {
        jz[c][c] = 1.0;
        for (a, &t) in durations.iter().enumerate() {
            jz[4 + c][t] = pl[c].grad[a];
        }
        for (b, &off) in late.weights.iter().zip(&late.offsets) {
            jz[4 + c][off + c] = b.value;
        }
    }
    jz[3][3] = 1.0;
    jz[7][tl] = 1.0;
    // J' H_z J.
    let mut t = [[0.0; U]; 8];
    for (a, trow) in t.iter_mut().enumerate() {
        for (e, &h) in hz[a].iter().enumerate() {
            if h != 0.0 {
                for (q, tq) in trow.iter_mut().enumerate() {
                    *tq += h * jz[e][q];
                }
            }
        }
    }
    for (a, jrow) in jz.iter().enumerate() {
        for (pp, &j) in jrow.iter().enumerate() {
            if j != 0.0 {
                for (q, h) in hu[pp].iter_mut().enumerate() {
                    *h += j * t[a][q];
                }
            }
        }
    }
    // The curvature of p_late: in (T_e, T_l), and across (T, point).
    for (c, l) in pl.iter().enumerate() {
        let g = gz[4 + c];
        if g == 0.0 {
            continue;
        }
        for (a, &ta) in durations.iter().enumerate() {
            for (e, &te) in durations.iter().enumerate() {
                hu[ta][te] += g * l.hess[a][e];
            }
        }
        for (b, &off) in late.weights.iter().zip(&late.offsets) {
            let k = off + c;
            for (a, &ta) in durations.iter().enumerate() {
                hu[ta][k] += g * b.grad[a];
                hu[k][ta] += g * b.grad[a];
            }
        }
    }
}

/// The flat pairwise kernel: see [`DynPairTerm::flat_kernel`]. Local
/// variables: 0..12 the earlier vehicle's four control points at `frac`,
/// 12 `T_early`, 13..31 six consecutive control points of the later
/// vehicle from `late_first`, 31 `T_late`. Inputs: `[p_early (3, m),
/// T_early, T_late, the four control points of the later vehicle's current
/// span (12)]` — one piece per span of the window.
struct FlatPair<T> {
    term: Arc<T>,
    place: PairPlace,
    scales: Vec<f64>,
}

impl<T> FlatPair<T> {
    fn late_span(&self, tau: f64) -> usize {
        window_span(&self.place.late_knots, self.place.late_first, tau)
    }
    fn map_for_span(&self, span: usize) -> [[f64; 32]; 17] {
        let pe: [[f64; 12]; 3] = spline_inputs(&self.place.early.n);
        let mut a = [[0.0; 32]; 17];
        for c in 0..3 {
            a[c][..12].copy_from_slice(&pe[c]);
        }
        a[3][12] = 1.0;
        a[4][31] = 1.0;
        let off = 13 + 3 * (span - self.place.late_first);
        for k in 0..12 {
            a[5 + k][off + k] = 1.0;
        }
        a
    }
}

impl<T: PairTerm> LinearTerm<32, 17> for FlatPair<T> {
    fn outputs(&self) -> usize {
        self.scales.len()
    }
    fn inputs(&self) -> [[f64; 32]; 17] {
        self.map_for_span(self.place.late_first)
    }
    fn pieces(&self) -> usize {
        SEP_WINDOW - 3
    }
    fn inputs_of(&self, p: usize) -> [[f64; 32]; 17] {
        self.map_for_span(self.place.late_first + p)
    }
    fn piece(&self, x: &[f64; 32]) -> usize {
        self.late_span(x[12] / x[31] * self.place.frac) - self.place.late_first
    }
    /// For export: the later vehicle's position on whichever span of its
    /// window `tau` falls in (the span chosen by
    /// [`ctp_autodiff::trace::select_less`] at the window's inner knots,
    /// as [`FlatPair::late_span`] clamps), from all 32 variables.
    fn eval_x<S: Scalar>(&self, x: &[S; 32], out: &mut Out<'_, S>) -> bool {
        let p = &self.place;
        let early: [[f64; 12]; 3] = spline_inputs(&p.early.n);
        let pe: [S; 3] = std::array::from_fn(|c| {
            let mut s = S::from(0.0);
            for (a, xi) in early[c].iter().zip(x) {
                if *a != 0.0 {
                    s += *xi * *a;
                }
            }
            s
        });
        let tau = x[12] / x[31] * p.frac;
        let knots = p.late_knots.as_slice();
        let span_pos = |k: usize, c: usize| -> S {
            let n = p.late_knots.basis_values(k, tau);
            let off = 13 + 3 * (k - p.late_first);
            let mut q = S::from(0.0);
            for (i, ni) in n.iter().enumerate() {
                q += x[off + 3 * i + c] * *ni;
            }
            q
        };
        let first = p.late_first;
        let pl: [S; 3] = std::array::from_fn(|c| {
            // spans first, first + 1, first + 2 of the window: span k
            // starts at knot k + 3
            ctp_autodiff::trace::select_less(
                tau,
                S::from(knots[first + 4]),
                || span_pos(first, c),
                || {
                    ctp_autodiff::trace::select_less(
                        tau,
                        S::from(knots[first + 5]),
                        || span_pos(first + 1, c),
                        || span_pos(first + 2, c),
                    )
                },
            )
        });
        // (the later vehicle's tau field is a constant of the point in
        // ctp's own evaluation; recorded, a term that reads it gets NaN and
        // is named by the export)
        self.rows_at(
            &[pe[0], pe[1], pe[2], x[12], pl[0], pl[1], pl[2], x[31]],
            f64::NAN,
            out,
        );
        true
    }
    fn eval<S: Scalar>(&self, u: &[S; 17], out: &mut Out<'_, S>) {
        let p = &self.place;
        let tau = u[3] / u[4] * p.frac;
        let n = p.late_knots.basis_values(self.late_span(tau.real()), tau);
        let mut pl = [S::from(0.0); 3];
        for (i, ni) in n.iter().enumerate() {
            for (c, q) in pl.iter_mut().enumerate() {
                *q += u[5 + 3 * i + c] * *ni;
            }
        }
        self.rows_at(
            &[u[0], u[1], u[2], u[3], pl[0], pl[1], pl[2], u[4]],
            tau.real(),
            out,
        );
    }
    /// The term reads 8 of the 17 inputs' functions: `z = [p_early (3),
    /// T_early, p_late (3, km), T_late]`. Its Hessian in `z` (dual numbers
    /// of size 8 instead of 17) and the derivatives of `p_late(T_e, T_l,
    /// control points)` give the Hessian in `u` by the chain rule:
    /// `H_u = J' H_z J + sum_c (df/dp_late,c) d^2 p_late,c / du^2`.
    fn hessian_u(&self, u: &[f64; 17], w: &[f64], hu: &mut [[f64; 17]; 17]) -> bool {
        let p = &self.place;
        let tau = u[3] / u[4] * p.frac;
        let span = self.late_span(tau);
        // The basis of the later vehicle's span in (T_e, T_l).
        let mut weights = [SecondOrder::<2>::default(); 4];
        second_order(
            &[u[3], u[4]],
            |t, out| {
                let tau = t[0] / t[1] * p.frac;
                for (i, n) in p.late_knots.basis_values(span, tau).into_iter().enumerate() {
                    out.set(i, n);
                }
            },
            |i, r| weights[i] = *r,
        );
        let late = LatePoints {
            weights,
            offsets: [5, 8, 11, 14],
        };
        pair_chain_hessian(u, 4, &late, w, |z, out| self.rows_at(z, tau, out), hu);
        true
    }
}

impl<T: PairTerm> FlatPair<T> {
    /// The rows at `z = [p_early (3), T_early, p_late (3, km), T_late]`
    /// (scaled units), the later vehicle at virtual time `tau_late`.
    fn rows_at<S: Scalar>(&self, z: &[S; 8], tau_late: f64, out: &mut Out<'_, S>) {
        let p = &self.place;
        let pl = [z[4], z[5], z[6]].map(|v| v * KM);
        let (e, l) = pair_states(
            [z[0], z[1], z[2]],
            z[3] * TIME,
            pl,
            z[7] * TIME,
            p.frac,
            tau_late,
        );
        let (a, b) = if p.j_early { (e, l) } else { (l, e) };
        scaled(&self.scales, out, |o| self.term.eval(&a, &b, o));
    }
}

/// The collocation pairwise kernel. Local variables: 0..3 the earlier
/// vehicle's position at node n (km), 3 `T_e`, 4..16 the positions of the
/// later vehicle's nodes `first..first+4`, 16 `T_l`. The later vehicle's
/// position is the linear interpolation of its node positions (extrapolated
/// linearly beyond the window).
struct NodePair<T> {
    term: Arc<T>,
    place: NodePairPlace,
    scales: Vec<f64>,
}

impl<T: PairTerm> Term<17> for NodePair<T> {
    fn outputs(&self) -> usize {
        self.scales.len()
    }
    fn eval<S: Scalar>(&self, x: &[S; 17], out: &mut Out<'_, S>) {
        let p = &self.place;
        let tau = x[3] / x[16] * p.frac;
        let s = tau * p.n_c as f64 - p.first as f64;
        let q = (s.real().floor().max(0.0) as usize).min(NODE_WINDOW - 2);
        let w = s - q as f64;
        let o = 4 + 3 * q;
        let pl: [S; 3] = std::array::from_fn(|c| (x[o + c] * (-w + 1.0) + x[o + 3 + c] * w) * KM);
        let (e, l) = pair_states(
            [x[0] * KM, x[1] * KM, x[2] * KM],
            x[3] * TIME,
            pl,
            x[16] * TIME,
            p.frac,
            tau.real(),
        );
        let (a, b) = if p.j_early { (e, l) } else { (l, e) };
        scaled(&self.scales, out, |o| self.term.eval(&a, &b, o));
    }
    /// By the chain rule of [`pair_chain_hessian`]: the later vehicle's
    /// position is the linear interpolation of two of its nodes, with a
    /// weight that depends on both durations (dual numbers of size 8 and 2
    /// instead of 17).
    fn hessian(&self, x: &[f64; 17], w: &[f64], h: &mut [[f64; 17]; 17]) -> bool {
        let p = &self.place;
        let tau = x[3] / x[16] * p.frac;
        let s = tau * p.n_c as f64 - p.first as f64;
        let q = (s.floor().max(0.0) as usize).min(NODE_WINDOW - 2);
        let mut weights = [SecondOrder::<2>::default(); 2];
        second_order(
            &[x[3], x[16]],
            |t, out| {
                let s = t[0] / t[1] * p.frac * p.n_c as f64 - p.first as f64;
                let w = s - q as f64;
                out.set(0, -w + 1.0);
                out.set(1, w);
            },
            |i, r| weights[i] = *r,
        );
        let late = LatePoints {
            weights,
            offsets: [4 + 3 * q, 7 + 3 * q],
        };
        let rows = |z: &[Dual2SVec64<8>; 8], out: &mut Out<'_, Dual2SVec64<8>>| {
            let (e, l) = pair_states(
                [z[0] * KM, z[1] * KM, z[2] * KM],
                z[3] * TIME,
                [z[4] * KM, z[5] * KM, z[6] * KM],
                z[7] * TIME,
                p.frac,
                tau,
            );
            let (a, b) = if p.j_early { (e, l) } else { (l, e) };
            scaled(&self.scales, out, |o| self.term.eval(&a, &b, o));
        };
        pair_chain_hessian(x, 16, &late, w, rows, h);
        true
    }
}

impl<T: PairTerm> DynPairTerm for DeclaredPair<T> {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn applies(&self, j: usize, k: usize) -> bool {
        self.0.applies(j, k)
    }
    fn rows(&self, j: usize, k: usize) -> Vec<Row> {
        self.0.rows(j, k)
    }
    fn reach(&self) -> f64 {
        self.0.reach()
    }
    fn hull_bounds(&self, hull: &[[f64; 3]; 4], slack: f64) -> Vec<Option<[f64; 2]>> {
        self.0.hull_bounds(hull, slack)
    }
    fn flat_kernel(&self, place: PairPlace, vars: [usize; 32]) -> Box<dyn Kernel> {
        let (j, k) = place.pair;
        let scales = self.0.rows(j, k).iter().map(|r| r.scale).collect();
        Box::new(LinearBlock::new(
            FlatPair {
                term: self.0.clone(),
                place,
                scales,
            },
            vars,
        ))
    }
    fn node_kernel(&self, place: NodePairPlace, vars: [usize; 17]) -> Box<dyn Kernel> {
        let (j, k) = place.pair;
        let scales = self.0.rows(j, k).iter().map(|r| r.scale).collect();
        Box::new(TermBlock::new(
            NodePair {
                term: self.0.clone(),
                place,
                scales,
            },
            vars,
        ))
    }
    fn values(
        &self,
        j: usize,
        k: usize,
        a: &VehicleAt<f64>,
        b: &VehicleAt<f64>,
        out: &mut Vec<f64>,
    ) {
        out.clear();
        let n = self.1.get((j, k), || self.0.rows(j, k).len());
        out.resize(n, f64::NAN);
        let (ea, eb) = pair_states(a.pos, a.duration, b.pos, b.duration, a.tau, b.tau);
        let mut sink = |i: usize, v: f64| out[i] = v;
        self.0.eval(&ea, &eb, &mut Out::new(&mut sink));
    }
}

/// Declare a pairwise term.
pub fn pair_term<T: PairTerm>(t: T) -> Arc<dyn DynPairTerm> {
    Arc::new(DeclaredPair(Arc::new(t), RowCounts::default()))
}

/// A [`DurationsTerm`] as the framework holds it.
pub trait DynDurationsTerm: Send + Sync {
    /// Name.
    fn name(&self) -> &str;
    /// Blocks.
    fn blocks(&self) -> Vec<([usize; 2], Vec<Row>)>;
    /// Kernel of block `b` on the two duration variables (scaled).
    fn kernel(&self, block: usize, vars: [usize; 2]) -> Box<dyn Kernel>;
    /// Rows (SI) of block `b` at durations (s).
    fn values(&self, block: usize, t: [f64; 2], out: &mut Vec<f64>);
}

struct DeclaredDurations<T>(Arc<T>);

struct DurBlock<T> {
    term: Arc<T>,
    block: usize,
    scales: Vec<f64>,
}

impl<T: DurationsTerm> Term<2> for DurBlock<T> {
    fn outputs(&self) -> usize {
        self.scales.len()
    }
    fn eval<S: Scalar>(&self, x: &[S; 2], out: &mut Out<'_, S>) {
        let t = [x[0] * TIME, x[1] * TIME];
        scaled(&self.scales, out, |o| self.term.eval(self.block, t, o));
    }
    fn linear(&self) -> bool {
        self.term.linear()
    }
}

impl<T: DurationsTerm> DynDurationsTerm for DeclaredDurations<T> {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn blocks(&self) -> Vec<([usize; 2], Vec<Row>)> {
        self.0.blocks()
    }
    fn kernel(&self, block: usize, vars: [usize; 2]) -> Box<dyn Kernel> {
        let scales = self.0.blocks()[block].1.iter().map(|r| r.scale).collect();
        Box::new(TermBlock::new(
            DurBlock {
                term: self.0.clone(),
                block,
                scales,
            },
            vars,
        ))
    }
    fn values(&self, block: usize, t: [f64; 2], out: &mut Vec<f64>) {
        out.clear();
        out.resize(self.0.blocks()[block].1.len(), f64::NAN);
        let mut sink = |i: usize, v: f64| out[i] = v;
        self.0.eval(block, t, &mut Out::new(&mut sink));
    }
}

/// Declare a mission-wide durations term.
pub fn durations_term<T: DurationsTerm>(t: T) -> Arc<dyn DynDurationsTerm> {
    Arc::new(DeclaredDurations(Arc::new(t)))
}

/// Every term of one solve: the mission's built-in terms and the user's.
#[derive(Clone, Default)]
pub struct TermSet {
    /// Vehicle terms (path, initial, terminal, costs), in order.
    pub vehicle: Vec<Arc<dyn DynVehicleTerm>>,
    /// Pairwise terms.
    pub pair: Vec<Arc<dyn DynPairTerm>>,
    /// Mission-wide duration terms.
    pub durations: Vec<Arc<dyn DynDurationsTerm>>,
}

impl std::fmt::Debug for TermSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TermSet")
            .field(
                "vehicle",
                &self.vehicle.iter().map(|t| t.name()).collect::<Vec<_>>(),
            )
            .field(
                "pair",
                &self.pair.iter().map(|t| t.name()).collect::<Vec<_>>(),
            )
            .field(
                "durations",
                &self.durations.iter().map(|t| t.name()).collect::<Vec<_>>(),
            )
            .finish()
    }
}

impl TermSet {
    /// Add every term of `other`.
    pub fn extend(&mut self, other: TermSet) {
        self.vehicle.extend(other.vehicle);
        self.pair.extend(other.pair);
        self.durations.extend(other.durations);
    }
    /// Names of all terms, in order (vehicle, pairwise, durations).
    pub fn names(&self) -> Vec<String> {
        self.vehicle
            .iter()
            .map(|t| t.name().to_string())
            .chain(self.pair.iter().map(|t| t.name().to_string()))
            .chain(self.durations.iter().map(|t| t.name().to_string()))
            .collect()
    }
}

/// `{vehicle}.{row}` for a one-place row, `{vehicle}.{row}[{where}]` for a
/// path row.
pub fn row_name(vehicle: &str, row: &str, place: Option<&str>) -> String {
    match place {
        Some(p) => format!("{vehicle}.{row}[{p}]"),
        None => format!("{vehicle}.{row}"),
    }
}

/// The NLP row specs (scaled bounds) of a vehicle term's rows at one place
/// (`None`: an initial or terminal term).
pub fn vehicle_row_specs(rows: &[Row], vehicle: &str, place: Option<&str>) -> Vec<RowSpec> {
    rows.iter()
        .map(|r| {
            RowSpec::range(
                row_name(vehicle, &r.name, place),
                r.lo / r.scale,
                r.hi / r.scale,
            )
        })
        .collect()
}

/// `{term}[{a},{b}]`: the name of a pairwise term's rows for one pair.
pub fn pair_label(term: &str, a: &str, b: &str) -> String {
    format!("{term}[{a},{b}]")
}

/// `{pair}[{tag}]` for a row named like its term, `{pair}.{row}[{tag}]`
/// otherwise (`pair` from [`pair_label`], `tag` the place).
pub fn pair_row_name(pair: &str, term: &str, row: &str, tag: &str) -> String {
    if row == term {
        format!("{pair}[{tag}]")
    } else {
        format!("{pair}.{row}[{tag}]")
    }
}

/// The NLP row specs of a pairwise term's rows at one place.
pub fn pair_row_specs(rows: &[Row], term: &str, pair: &str, tag: &str) -> Vec<RowSpec> {
    rows.iter()
        .map(|r| {
            RowSpec::range(
                pair_row_name(pair, term, &r.name, tag),
                r.lo / r.scale,
                r.hi / r.scale,
            )
        })
        .collect()
}

/// Add every mission-wide duration term (timing, eq 8) of `terms` to `b`,
/// on the duration variables `t_var(j)`: the same rows in every
/// transcription.
pub fn add_duration_terms(
    b: &mut ctp_autodiff::ProblemBuilder,
    terms: &TermSet,
    t_var: impl Fn(usize) -> usize,
) {
    for term in &terms.durations {
        for (bi, (vs, rows)) in term.blocks().into_iter().enumerate() {
            let specs = rows
                .iter()
                .map(|r| RowSpec::range(r.name.clone(), r.lo / r.scale, r.hi / r.scale))
                .collect();
            let label = rows
                .first()
                .map_or(term.name().to_string(), |r| r.name.clone());
            b.add_kernel_constraint(label, term.kernel(bi, [t_var(vs[0]), t_var(vs[1])]), specs);
        }
    }
}

/// The place tag of a path point: the collocation index `n` when `tau`
/// is on the grid, else `tau=0.123456`.
pub fn place_tag(tau: f64, n_c: usize) -> String {
    let k = tau * n_c as f64;
    if (k - k.round()).abs() < 1e-9 {
        format!("{}", k.round() as usize)
    } else {
        format!("tau={tau:.6}")
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::builtin::Separation;
    use crate::problems::window_for;
    use ctp_autodiff::dual_hessian_u;

    /// A pairwise term that reads everything a pair term may read (both
    /// positions, the common time and both durations), nonlinearly, with
    /// two rows.
    struct Everything;
    impl PairTerm for Everything {
        fn name(&self) -> &str {
            "everything"
        }
        fn rows(&self, _j: usize, _k: usize) -> Vec<Row> {
            vec![
                Row::at_least("a", 0.0).scale(KM).unit("m"),
                Row::at_least("b", 0.0).unit("-"),
            ]
        }
        fn eval<S: Scalar>(&self, a: &VehicleAt<S>, b: &VehicleAt<S>, out: &mut Out<'_, S>) {
            let d: [S; 3] = std::array::from_fn(|c| a.pos[c] - b.pos[c]);
            let s = d[0] * d[0] + d[1] * d[1] * 2.0 + d[2] * d[2];
            out.set(
                0,
                s.sqrt() * (a.t / a.duration).sin() + b.duration * d[0] * 1e-3,
            );
            out.set(
                1,
                (b.t / b.duration).powi(2) * a.pos[2] * 1e-3 + (a.duration * b.duration).ln(),
            );
        }
    }

    /// The tests' seeded generator (`rand`'s xoshiro256++).
    pub(crate) type Seeded = rand::rngs::Xoshiro256PlusPlus;

    /// A generator seeded by `seed`: the same numbers on every run.
    pub(crate) fn seeded(seed: u64) -> Seeded {
        rand::SeedableRng::seed_from_u64(seed)
    }

    /// A pseudo-random number in [0, 1).
    pub(crate) fn pseudo(k: &mut Seeded) -> f64 {
        rand::RngExt::random(k)
    }

    /// `fast` equals `dual` to 1e-12 of the largest entry (not all zero).
    pub(crate) fn assert_same_hessian<const N: usize>(
        fast: &[[f64; N]; N],
        dual: &[[f64; N]; N],
        what: &str,
    ) {
        let big = dual.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(big > 0.0, "{what}: zero Hessian");
        for p in 0..N {
            for q in 0..N {
                let e = (fast[p][q] - dual[p][q]).abs();
                assert!(
                    e <= 1e-12 * big,
                    "{what}: H[{p}][{q}] {} against {} (largest {big})",
                    fast[p][q],
                    dual[p][q]
                );
            }
        }
    }

    /// The chain-rule Hessian of the flat pairwise kernel equals the one by
    /// dual numbers of all 17 inputs, to rounding, on every span of the
    /// later vehicle's window, both ways round.
    fn chain_rule_matches_dual_numbers<T: PairTerm>(term: T) {
        let term = Arc::new(term);
        let scales: Vec<f64> = term.rows(0, 1).iter().map(|r| r.scale).collect();
        let knots = Knots::new(20);
        let mut seed = seeded(7);
        for &(frac, ratio) in &[
            (0.3, 0.93),
            (0.71, 0.88),
            (1.0, 0.95),
            (0.05, 1.0),
            (0.5, 0.97),
        ] {
            for j_early in [true, false] {
                let place = PairPlace {
                    pair: (0, 1),
                    j_early,
                    early: knots.basis_at(frac),
                    frac,
                    late_knots: knots.clone(),
                    late_first: window_for(&knots, frac * ratio),
                };
                let pair = FlatPair {
                    term: term.clone(),
                    place,
                    scales: scales.clone(),
                };
                for _ in 0..4 {
                    let mut u = [0.0; 17];
                    for v in u.iter_mut().take(3) {
                        *v = 10.0 + pseudo(&mut seed);
                    }
                    u[3] = 4.5;
                    u[4] = 4.5 / ratio * (1.0 + 0.02 * (pseudo(&mut seed) - 0.5));
                    for v in u.iter_mut().skip(5) {
                        *v = 10.5 + pseudo(&mut seed);
                    }
                    let w: Vec<f64> = (0..scales.len()).map(|_| pseudo(&mut seed) - 0.3).collect();
                    let (mut fast, mut dual) = ([[0.0; 17]; 17], [[0.0; 17]; 17]);
                    assert!(pair.hessian_u(&u, &w, &mut fast));
                    dual_hessian_u(&pair, &u, &w, &mut dual);
                    let what = format!("{} frac {frac} j_early {j_early}", term.name());
                    assert_same_hessian(&fast, &dual, &what);
                }
            }
        }
    }

    /// The same for the collocation pairwise kernel: its chain-rule
    /// Hessian equals the one by dual numbers of all 17 variables, with
    /// the later vehicle inside its node window and beyond it.
    fn node_chain_rule_matches_dual_numbers<T: PairTerm>(term: T) {
        let term = Arc::new(term);
        let scales: Vec<f64> = term.rows(0, 1).iter().map(|r| r.scale).collect();
        let n_c = 20;
        let mut seed = seeded(11);
        for &(frac, ratio) in &[
            (0.3, 0.93),
            (0.7, 0.88),
            (1.0, 0.95),
            (0.05, 1.0),
            (0.5, 1.04),
        ] {
            for j_early in [true, false] {
                let first = crate::collocation::node_window_for(n_c, frac * ratio);
                let place = NodePairPlace {
                    pair: (0, 1),
                    j_early,
                    frac,
                    n_c,
                    first,
                };
                let pair = NodePair {
                    term: term.clone(),
                    place,
                    scales: scales.clone(),
                };
                for _ in 0..4 {
                    let mut x = [0.0; 17];
                    for v in x.iter_mut() {
                        *v = 10.0 + pseudo(&mut seed);
                    }
                    x[3] = 4.5;
                    x[16] = 4.5 / ratio * (1.0 + 0.1 * (pseudo(&mut seed) - 0.5));
                    let w: Vec<f64> = (0..scales.len()).map(|_| pseudo(&mut seed) - 0.3).collect();
                    let (mut fast, mut dual) = ([[0.0; 17]; 17], [[0.0; 17]; 17]);
                    assert!(pair.hessian(&x, &w, &mut fast));
                    ctp_autodiff::dual_hessian(&pair, &x, &w, &mut dual);
                    let what = format!("{} frac {frac} j_early {j_early}", term.name());
                    assert_same_hessian(&fast, &dual, &what);
                }
            }
        }
    }

    #[test]
    fn the_node_pair_chain_rule_matches_dual_numbers_for_separation() {
        node_chain_rule_matches_dual_numbers(Separation { d_safe: 2000.0 });
    }

    #[test]
    fn the_node_pair_chain_rule_matches_dual_numbers_for_a_term_reading_times_and_durations() {
        node_chain_rule_matches_dual_numbers(Everything);
    }

    #[test]
    fn the_flat_pair_chain_rule_matches_dual_numbers_for_separation() {
        chain_rule_matches_dual_numbers(Separation { d_safe: 2000.0 });
    }

    #[test]
    fn the_flat_pair_chain_rule_matches_dual_numbers_for_a_term_reading_times_and_durations() {
        chain_rule_matches_dual_numbers(Everything);
    }
}
