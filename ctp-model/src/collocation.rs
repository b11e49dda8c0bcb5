//! Problem 2 by direct collocation: the baseline that the flatness approach
//! claims to beat (MODEL.md, "Problems 1-3").
//!
//! # Transcription
//!
//! Virtual time tau in [0, 1] on the uniform grid tau_n = n / N_c,
//! n = 0..N_c. Per vehicle j the decision variables are, at every node n,
//! the state `x, y, h` (km), `v` (100 m/s), `gamma`, `psi` (rad) and the
//! controls in the smooth form `A = n_h cos mu`, `n_x`, `B = n_h sin mu`
//! (g), then the duration `T` (100 s): `9 (N_c + 1) + 1` variables per
//! vehicle.
//!
//! The dynamics (22) `x' = T f(x, u)` are imposed by **trapezoidal**
//! defects `x_{n+1} - x_n - (h/2) T (f_n + f_{n+1}) = 0`, scaled by the
//! state units. Trapezoidal rather than Hermite–Simpson: it uses exactly
//! the nodes at which the path constraints of the flat model are imposed
//! (no midpoint variables, so the comparison is node-for-node the same
//! grid), it is the textbook baseline, and its second-order error at
//! N_c = 100 is already far below the verification tolerances of positions
//! (see the tests). Hermite–Simpson would add 9 midpoint variables per
//! interval and a denser defect; it would only make the baseline larger.
//!
//! Path constraints, initial and terminal conditions, the objective and
//! the pairwise rows are the **same declarations** as Problem 4's
//! ([`crate::declare`], [`crate::builtin`], user terms), evaluated at the
//! node states and controls ([`crate::declare::VehicleAt::from_node`])
//! instead of the flatness map.
//!
//! Collision (eq 7) at common true times `t_n = n T_e / N_c`: the earlier
//! vehicle sits on node n, the later one at `tau = (n / N_c) T_e / T_l`,
//! where its position is the **linear interpolation** of its node positions.
//! The interval that tau falls in moves with both durations; each row reads
//! a window of four consecutive nodes of the later vehicle (three
//! intervals) chosen around tau at the start point, picks the interval by
//! the real part of tau and extrapolates the end intervals linearly beyond
//! the window. The interpolant is continuous but only piecewise smooth in
//! tau (kinks at nodes), which is the price of the transcription.
//!
//! Two safeguard variable bounds that the flat model does not need: `v >= 10
//! m/s` and `|gamma| <= 89.5 deg`, because `f` divides by `v` and
//! `v cos(gamma)`; both are far outside Table 1 and inactive at solutions.

use crate::bspline::{Knots, Spline};
use crate::declare::{
    add_duration_terms, pair_label, pair_row_specs, row_name, vehicle_row_specs, Kind,
    NodePairPlace, TermSet, NODE_WINDOW,
};
use crate::geometry::dist3;
use crate::mission::{Discretization, Mission};
use crate::problems::{Problem2, Problem4};
use crate::scaling::{KM, SPEED, TIME};
use crate::trajectory::{duration_bounds, ModelError, Trajectory};
use ctp_autodiff::{second_order, Out, Problem, ProblemBuilder, RowSpec, Scalar, Term, VarSpec};
use serde::{Deserialize, Serialize};

/// Variables per node: 6 states and 3 controls.
pub const NODE_VARS: usize = 9;
/// Units (SI per scaled unit) of the six states.
pub const STATE_SCALE: [f64; 6] = [KM, KM, KM, SPEED, 1.0, 1.0];
/// State names.
pub const STATE_NAMES: [&str; 6] = ["x", "y", "h", "v", "gamma", "psi"];
/// Control names (smooth form).
pub const CONTROL_NAMES: [&str; 3] = ["A", "n_x", "B"];

/// Eqs (14)-(15) generic over the scalar: `xdot = f(x, u)` with the state
/// in SI units and `u = (A, n_x, B)`. Agrees with
/// [`crate::flatness::dynamics`].
pub fn dynamics_s<S: Scalar>(x: &[S; 6], u: &[S; 3], g: f64) -> [S; 6] {
    let [_, _, _, v, gamma, psi] = *x;
    let [a, n_x, b] = *u;
    let (cg, sg) = (gamma.cos(), gamma.sin());
    [
        v * cg * psi.cos(),
        v * cg * psi.sin(),
        v * sg,
        (n_x - sg) * g,
        (a - cg) * g / v,
        b * g / (v * cg),
    ]
}

/// SI state from six scaled node variables.
fn si_state<S: Scalar>(x: &[S]) -> [S; 6] {
    std::array::from_fn(|i| x[i] * STATE_SCALE[i])
}

/// Trapezoidal defect of one interval. Local variables: node n (9), node
/// n+1 (9), T. Rows (scaled state units, `== 0`):
/// `x_{n+1} - x_n - (h/2) T (f_n + f_{n+1})`.
#[derive(Clone, Debug)]
pub struct DefectTerm {
    /// Interval length in tau.
    pub h: f64,
    /// Gravity.
    pub g: f64,
}

impl Term<19> for DefectTerm {
    fn outputs(&self) -> usize {
        6
    }
    fn eval<S: Scalar>(&self, x: &[S; 19], out: &mut Out<'_, S>) {
        let s0 = si_state(&x[0..6]);
        let s1 = si_state(&x[9..15]);
        let f0 = dynamics_s(&s0, &[x[6], x[7], x[8]], self.g);
        let f1 = dynamics_s(&s1, &[x[15], x[16], x[17]], self.g);
        let t = x[18] * TIME;
        for i in 0..6 {
            let d = (s1[i] - s0[i]) - t * (f0[i] + f1[i]) * (0.5 * self.h);
            out.set(i, d / STATE_SCALE[i]);
        }
    }
    /// The rows are `linear - t (F(z_n) + F(z_{n+1}))` with `t` the
    /// duration and `F` the weighted dynamics of one node's 9 variables:
    /// the Hessian has the blocks `-t H_F(z_n)`, `-t H_F(z_{n+1})` and their
    /// `(z, T)` borders `-TIME grad F`, nothing between the two nodes.
    /// Dual numbers of size 9, twice, instead of 19.
    fn hessian(&self, x: &[f64; 19], w: &[f64], h: &mut [[f64; 19]; 19]) -> bool {
        let t = x[18] * TIME;
        let coef: [f64; 6] = std::array::from_fn(|i| w[i] * 0.5 * self.h / STATE_SCALE[i]);
        for node in [0, 9] {
            let z: [f64; 9] = std::array::from_fn(|k| x[node + k]);
            second_order(
                &z,
                |z, out| {
                    let f = dynamics_s(&si_state(&z[0..6]), &[z[6], z[7], z[8]], self.g);
                    let mut s = f[0] * coef[0];
                    for i in 1..6 {
                        s += f[i] * coef[i];
                    }
                    out.set(0, s);
                },
                |_, r| {
                    for a in 0..9 {
                        for b in 0..9 {
                            h[node + a][node + b] -= t * r.hess[a][b];
                        }
                        h[node + a][18] -= TIME * r.grad[a];
                        h[18][node + a] -= TIME * r.grad[a];
                    }
                },
            );
        }
        true
    }
}

/// One vehicle of a collocation solution, SI units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CollocationVehicle {
    /// Name.
    pub name: String,
    /// Duration T, s.
    pub duration_s: f64,
    /// Node virtual times tau_n.
    pub taus: Vec<f64>,
    /// States (x, y, h, v, gamma, psi) at the nodes: m, m/s, rad.
    pub states: Vec<[f64; 6]>,
    /// Controls (A, n_x, B) = (n_h cos mu, n_x, n_h sin mu) at the nodes, g.
    pub controls: Vec<[f64; 3]>,
}

impl CollocationVehicle {
    /// States and controls linearly interpolated at `tau`.
    pub fn at(&self, tau: f64) -> ([f64; 6], [f64; 3]) {
        let n = self.taus.len() - 1;
        let k = self.taus.partition_point(|&t| t <= tau).clamp(1, n) - 1;
        let w = ((tau - self.taus[k]) / (self.taus[k + 1] - self.taus[k])).clamp(0.0, 1.0);
        let lerp = |a: f64, b: f64| a + w * (b - a);
        (
            std::array::from_fn(|i| lerp(self.states[k][i], self.states[k + 1][i])),
            std::array::from_fn(|i| lerp(self.controls[k][i], self.controls[k + 1][i])),
        )
    }
}

/// A collocation solution (or start point).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CollocationSolution {
    /// Per vehicle, in the mission's order.
    pub vehicles: Vec<CollocationVehicle>,
}

impl CollocationSolution {
    /// The same solution on the uniform grid of `n_c` intervals (linear
    /// interpolation of states and controls: the multiresolution step).
    pub fn resample(&self, n_c: usize) -> Self {
        let taus: Vec<f64> = (0..=n_c).map(|n| n as f64 / n_c as f64).collect();
        Self {
            vehicles: self
                .vehicles
                .iter()
                .map(|v| {
                    let (states, controls) = taus.iter().map(|&t| v.at(t)).unzip();
                    CollocationVehicle {
                        name: v.name.clone(),
                        duration_s: v.duration_s,
                        taus: taus.clone(),
                        states,
                        controls,
                    }
                })
                .collect(),
        }
    }
}

impl Problem2 {
    /// The baseline that branches here: Problem 2 transcribed directly by
    /// trapezoidal collocation on `n_c` intervals (states and controls at
    /// the nodes, dynamics as defects).
    pub fn to_collocation(self, n_c: usize) -> Result<CollocationProblem, ModelError> {
        CollocationProblem::new(self.mission, n_c)
    }
}

/// Problem 2 transcribed by trapezoidal collocation on `N_c` intervals.
///
/// Variables per vehicle j (in this order): for n = 0..=N_c the node
/// variables `UCAV.{x,y,h,v,gamma,psi,A,n_x,B}[n]` (km, 100 m/s, rad, g),
/// then `UCAV.T` (100 s).
#[derive(Clone, Debug)]
pub struct CollocationProblem {
    /// The mission.
    pub mission: Mission,
    /// Every term of the NLP (the same declarations as Problem 4's).
    pub terms: TermSet,
    n_c: usize,
}

impl CollocationProblem {
    /// Lay out the NLP on `n_c` intervals.
    pub fn new(mission: Mission, n_c: usize) -> Result<Self, ModelError> {
        let min = if mission.vehicles.len() > 1 {
            NODE_WINDOW - 1
        } else {
            1
        };
        if n_c < min {
            return Err(ModelError::Discretization(format!(
                "collocation: N_c = {n_c}, need at least {min}"
            )));
        }
        let terms = crate::builtin::mission_terms(&mission);
        Ok(Self {
            mission,
            terms,
            n_c,
        })
    }

    /// Add user terms (after the built-in ones).
    pub fn add_terms(&mut self, t: TermSet) {
        self.terms.extend(t);
    }

    /// Collocation intervals.
    pub fn n_c(&self) -> usize {
        self.n_c
    }

    /// Use `n_c` intervals (multiresolution).
    pub fn set_collocation(&mut self, n_c: usize) -> Result<(), ModelError> {
        let mut next = Self::new(self.mission.clone(), n_c)?;
        next.terms = std::mem::take(&mut self.terms);
        *self = next;
        Ok(())
    }

    /// Variables per vehicle.
    pub fn vars_per_vehicle(&self) -> usize {
        NODE_VARS * (self.n_c + 1) + 1
    }

    fn node_var(&self, j: usize, n: usize, k: usize) -> usize {
        j * self.vars_per_vehicle() + NODE_VARS * n + k
    }

    fn t_var(&self, j: usize) -> usize {
        j * self.vars_per_vehicle() + NODE_VARS * (self.n_c + 1)
    }

    /// The flat model's first guess (straight line to the AAR centre at
    /// the initial speed), sampled at the nodes with the flatness map.
    pub fn initial_guess(&self) -> CollocationSolution {
        let d = Discretization {
            collocation_intervals: self.n_c,
            ..self.mission.discretization.clone()
        };
        let guess = Problem4::new(self.mission.clone(), d)
            .map(|p| p.initial_guess())
            .unwrap_or_else(|_| {
                self.mission
                    .vehicles
                    .iter()
                    .map(|v| Trajectory {
                        name: v.name.clone(),
                        duration: dist3(&v.ip, &v.aar_center) / v.speed,
                        spline: Spline::straight_line(v.ip, v.aar_center, 4),
                    })
                    .collect()
            });
        Self::sample(&guess, self.n_c, self.mission.g)
    }

    /// States and controls of flat trajectories at the nodes of `n_c`
    /// intervals (headings unwrapped to be continuous).
    pub fn sample(traj: &[Trajectory], n_c: usize, g: f64) -> CollocationSolution {
        let taus: Vec<f64> = (0..=n_c).map(|n| n as f64 / n_c as f64).collect();
        CollocationSolution {
            vehicles: traj
                .iter()
                .map(|t| {
                    let mut states: Vec<[f64; 6]> = Vec::with_capacity(taus.len());
                    let mut controls = Vec::with_capacity(taus.len());
                    for &tau in &taus {
                        let s = t.state(tau, g);
                        let mut psi = s.psi;
                        if let Some(prev) = states.last() {
                            psi = prev[5] + crate::flatness::wrap_angle(psi - prev[5]);
                        }
                        states.push([s.pos[0], s.pos[1], s.pos[2], s.v, s.gamma, psi]);
                        controls.push([s.a, s.n_x, s.b]);
                    }
                    CollocationVehicle {
                        name: t.name.clone(),
                        duration_s: t.duration,
                        taus: taus.clone(),
                        states,
                        controls,
                    }
                })
                .collect(),
        }
    }

    /// Scaled NLP point of a solution on this grid.
    pub fn encode(&self, sol: &CollocationSolution) -> Result<Vec<f64>, ModelError> {
        if sol.vehicles.len() != self.mission.vehicles.len() {
            return Err(ModelError::Start(format!(
                "{} vehicles for {}",
                sol.vehicles.len(),
                self.mission.vehicles.len()
            )));
        }
        let mut x = Vec::with_capacity(sol.vehicles.len() * self.vars_per_vehicle());
        for v in &sol.vehicles {
            if v.states.len() != self.n_c + 1 || v.controls.len() != self.n_c + 1 {
                return Err(ModelError::Start(format!(
                    "{} has {} nodes, the grid {}",
                    v.name,
                    v.states.len(),
                    self.n_c + 1
                )));
            }
            for (s, u) in v.states.iter().zip(&v.controls) {
                x.extend((0..6).map(|i| s[i] / STATE_SCALE[i]));
                x.extend(u);
            }
            x.push(v.duration_s / TIME);
        }
        Ok(x)
    }

    /// The solution of a scaled NLP point.
    pub fn decode(&self, x: &[f64]) -> CollocationSolution {
        let taus: Vec<f64> = (0..=self.n_c).map(|n| n as f64 / self.n_c as f64).collect();
        CollocationSolution {
            vehicles: self
                .mission
                .vehicles
                .iter()
                .enumerate()
                .map(|(j, v)| {
                    let node = |n: usize, k: usize| x[self.node_var(j, n, k)];
                    CollocationVehicle {
                        name: v.name.clone(),
                        duration_s: x[self.t_var(j)] * TIME,
                        taus: taus.clone(),
                        states: (0..=self.n_c)
                            .map(|n| std::array::from_fn(|k| node(n, k) * STATE_SCALE[k]))
                            .collect(),
                        controls: (0..=self.n_c)
                            .map(|n| std::array::from_fn(|k| node(n, 6 + k)))
                            .collect(),
                    }
                })
                .collect(),
        }
    }

    /// Largest trapezoidal defect of `sol` (scaled state units), evaluated
    /// in plain `f64` with [`crate::flatness::dynamics`].
    pub fn max_defect(&self, sol: &CollocationSolution) -> f64 {
        let g = self.mission.g;
        let mut worst: f64 = 0.0;
        for v in &sol.vehicles {
            for n in 0..v.taus.len() - 1 {
                let h = v.taus[n + 1] - v.taus[n];
                let c = |u: &[f64; 3]| crate::flatness::Controls {
                    a: u[0],
                    n_x: u[1],
                    b: u[2],
                };
                let f0 = crate::flatness::dynamics(&v.states[n], &c(&v.controls[n]), g);
                let f1 = crate::flatness::dynamics(&v.states[n + 1], &c(&v.controls[n + 1]), g);
                for i in 0..6 {
                    let d = v.states[n + 1][i]
                        - v.states[n][i]
                        - 0.5 * h * v.duration_s * (f0[i] + f1[i]);
                    worst = worst.max((d / STATE_SCALE[i]).abs());
                }
            }
        }
        worst
    }

    /// [`fit_trajectories`] with the mission's gravity.
    pub fn fit_trajectories(&self, sol: &CollocationSolution, m: usize) -> Vec<Trajectory> {
        fit_trajectories(sol, m, self.mission.g)
    }

    /// Build the sparse NLP around `start` (which also sets the windows of
    /// the collision terms and the starting point).
    pub fn build(&self, start: &CollocationSolution) -> Result<Problem, ModelError> {
        let ms = &self.mission;
        let n_c = self.n_c;
        let x0 = self.encode(start)?;
        let mut b = ProblemBuilder::new();
        let inf = f64::INFINITY;
        let v_min = 10.0 / SPEED;
        let g_max = 89.5f64.to_radians();
        for (j, v) in ms.vehicles.iter().enumerate() {
            for n in 0..=n_c {
                for (k, nm) in STATE_NAMES.iter().chain(&CONTROL_NAMES).enumerate() {
                    let (lo, hi) = match k {
                        3 => (v_min, inf),
                        4 => (-g_max, g_max),
                        _ => (-inf, inf),
                    };
                    let i = self.node_var(j, n, k);
                    b.add_var(VarSpec {
                        name: format!("{}.{nm}[{n}]", v.name),
                        lo,
                        hi,
                        start: x0[i].clamp(lo, hi),
                    });
                }
            }
            // the same bounds on T as the flat model
            let (lo, hi) = duration_bounds(ms, j);
            b.add_var(VarSpec {
                name: format!("{}.T", v.name),
                lo: lo / TIME,
                hi: hi / TIME,
                start: x0[self.t_var(j)].clamp(lo / TIME, hi / TIME),
            });
        }
        for (j, v) in ms.vehicles.iter().enumerate() {
            let name = &v.name;
            let nv = |n: usize, k: usize| self.node_var(j, n, k);
            let tj = self.t_var(j);
            // dynamics defects (eq 22)
            for n in 0..n_c {
                let vars: [usize; 19] = std::array::from_fn(|i| match i {
                    0..=8 => nv(n, i),
                    9..=17 => nv(n + 1, i - 9),
                    _ => tj,
                });
                b.add_constraint(
                    format!("{name}.defect[{n}]"),
                    DefectTerm {
                        h: 1.0 / n_c as f64,
                        g: ms.g,
                    },
                    vars,
                    STATE_NAMES
                        .iter()
                        .map(|s| RowSpec::eq(format!("{name}.defect.{s}[{n}]"), 0.0))
                        .collect(),
                );
            }
            // the declared terms at the nodes
            let node = |n: usize| -> [usize; 10] {
                std::array::from_fn(|k| if k < 9 { nv(n, k) } else { tj })
            };
            for term in self.terms.vehicle.iter().filter(|t| t.applies(j)) {
                let rows = term.rows(j);
                let specs = |place: Option<&str>| vehicle_row_specs(&rows, name, place);
                let label = |place: Option<&str>| row_name(name, term.name(), place);
                let tau = |n: usize| n as f64 / n_c as f64;
                match term.kind() {
                    Kind::Path => {
                        for n in 0..=n_c {
                            let tag = n.to_string();
                            let k = term.node_kernel(j, tau(n), ms.g, 1.0, node(n));
                            b.add_kernel_constraint(label(Some(&tag)), k, specs(Some(&tag)));
                        }
                    }
                    Kind::Initial => {
                        let k = term.node_kernel(j, 0.0, ms.g, 1.0, node(0));
                        b.add_kernel_constraint(label(None), k, specs(None));
                    }
                    Kind::Terminal => {
                        let k = term.node_kernel(j, 1.0, ms.g, 1.0, node(n_c));
                        b.add_kernel_constraint(label(None), k, specs(None));
                    }
                    Kind::RunningCost => {
                        for n in 0..=n_c {
                            let w = if n == 0 || n == n_c { 0.5 } else { 1.0 } / n_c as f64;
                            let k = term.node_kernel(j, tau(n), ms.g, w, node(n));
                            b.add_kernel_objective(label(Some(&n.to_string())), k);
                        }
                    }
                    Kind::TerminalCost | Kind::DurationCost => {
                        let k = term.node_kernel(j, 1.0, ms.g, 1.0, node(n_c));
                        b.add_kernel_objective(label(None), k);
                    }
                }
            }
        }
        // mission-wide duration terms (timing, eq 8)
        add_duration_terms(&mut b, &self.terms, |j| self.t_var(j));
        // pairwise terms at common true times (eq 7), every row
        let ranks = ms.timing.ranks(ms.vehicles.len());
        for term in &self.terms.pair {
            for j in 0..ms.vehicles.len() {
                for k in j + 1..ms.vehicles.len() {
                    if !term.applies(j, k) {
                        continue;
                    }
                    let (e, l) = if ranks[k] < ranks[j] { (k, j) } else { (j, k) };
                    let pair = pair_label(term.name(), &ms.vehicles[j].name, &ms.vehicles[k].name);
                    let rows = term.rows(j, k);
                    let ratio = start.vehicles[e].duration_s / start.vehicles[l].duration_s;
                    for n in 0..=n_c {
                        let frac = n as f64 / n_c as f64;
                        let first = node_window_for(n_c, frac * ratio);
                        let vars: [usize; 17] = std::array::from_fn(|i| match i {
                            0..=2 => self.node_var(e, n, i),
                            3 => self.t_var(e),
                            4..=15 => self.node_var(l, first + (i - 4) / 3, (i - 4) % 3),
                            _ => self.t_var(l),
                        });
                        let place = NodePairPlace {
                            pair: (j, k),
                            j_early: e == j,
                            frac,
                            n_c,
                            first,
                        };
                        let specs = pair_row_specs(&rows, term.name(), &pair, &n.to_string());
                        b.add_kernel_constraint(
                            format!("{pair}[{n}]"),
                            term.node_kernel(place, vars),
                            specs,
                        );
                    }
                }
            }
        }
        Ok(b.build()?)
    }
}

/// Window start (first of four nodes) for a later vehicle whose tau is
/// near `tau`.
pub fn node_window_for(n_c: usize, tau: f64) -> usize {
    let k = (tau.clamp(0.0, 1.0) * n_c as f64).floor() as usize;
    k.saturating_sub(1).min(n_c + 1 - NODE_WINDOW)
}

fn node_derivatives(s: &[f64; 6], u: &[f64; 3], t: f64, g: f64) -> ([f64; 3], [f64; 3]) {
    let [_, _, _, v, gm, ps] = *s;
    let f = crate::flatness::dynamics(
        s,
        &crate::flatness::Controls {
            a: u[0],
            n_x: u[1],
            b: u[2],
        },
        g,
    );
    let (vd, gd, pd) = (f[3], f[4], f[5]);
    let (cg, sg, cp, sp) = (gm.cos(), gm.sin(), ps.cos(), ps.sin());
    let dir = [cg * cp, cg * sp, sg];
    let d_g = [-sg * cp, -sg * sp, cg];
    let d_p = [-cg * sp, cg * cp, 0.0];
    let vel: [f64; 3] = std::array::from_fn(|c| v * dir[c]);
    let acc: [f64; 3] = std::array::from_fn(|c| vd * dir[c] + v * (gd * d_g[c] + pd * d_p[c]));
    (vel.map(|c| c * t), acc.map(|c| c * t * t))
}

/// Clamped cubic B-splines with `m` control points through the node
/// positions of a collocation solution, for the interchange file and the
/// independent check.
///
/// A weighted least-squares fit of the node positions, velocities
/// `rho' = T v (cos gamma cos psi, cos gamma sin psi, sin gamma)` and
/// accelerations `rho'' = T^2 d(velocity)/dt` (from the node controls and
/// eqs 14-15), rows weighted by `h^d` (h = node spacing, d = derivative
/// order) so that all are lengths; with the first three and last two
/// control points fixed so that the spline reproduces the node-0 position,
/// velocity and acceleration (hence the initial state and controls) and the
/// terminal position and velocity (hence the terminal state) exactly.
///
/// # Panics
/// If `m < 6` or a vehicle has fewer than `m` nodes.
pub fn fit_trajectories(sol: &CollocationSolution, m: usize, g: f64) -> Vec<Trajectory> {
    assert!(m >= 6, "fit_trajectories: m = {m}, need at least 6");
    let knots = Knots::new(m);
    let b0 = knots.basis_at(0.0);
    let b1 = knots.basis_at(1.0);
    sol.vehicles
        .iter()
        .map(|v| {
            let last = v.states.len() - 1;
            let (d1_0, d2_0) = node_derivatives(&v.states[0], &v.controls[0], v.duration_s, g);
            let (d1_1, _) = node_derivatives(&v.states[last], &v.controls[last], v.duration_s, g);
            let mut fixed = vec![None::<[f64; 3]>; m];
            // tau = 0: basis first = 0; p = P0, p' = n1[0] P0 + n1[1] P1,
            // p'' = n2[0] P0 + n2[1] P1 + n2[2] P2.
            let n = &b0.n;
            let p0: [f64; 3] = std::array::from_fn(|c| v.states[0][c]);
            let p1: [f64; 3] = std::array::from_fn(|c| (d1_0[c] - n[1][0] * p0[c]) / n[1][1]);
            let p2: [f64; 3] =
                std::array::from_fn(|c| (d2_0[c] - n[2][0] * p0[c] - n[2][1] * p1[c]) / n[2][2]);
            // tau = 1: basis first = m - 4; p = P_{m-1},
            // p' = n1[2] P_{m-2} + n1[3] P_{m-1}.
            let n = &b1.n;
            let q1: [f64; 3] = std::array::from_fn(|c| v.states[last][c]);
            let q0: [f64; 3] = std::array::from_fn(|c| (d1_1[c] - n[1][3] * q1[c]) / n[1][2]);
            fixed[0] = Some(p0);
            fixed[1] = Some(p1);
            fixed[2] = Some(p2);
            fixed[m - 2] = Some(q0);
            fixed[m - 1] = Some(q1);
            let free: Vec<usize> = (0..m).filter(|&i| fixed[i].is_none()).collect();
            let col = |i: usize| free.iter().position(|&f| f == i);
            let nodes = v.taus.len();
            let mut a = nalgebra::DMatrix::<f64>::zeros(3 * nodes, free.len());
            let mut rhs = nalgebra::DMatrix::<f64>::zeros(3 * nodes, 3);
            // rows (node, derivative d), weighted by h^d so that every row
            // is a length: position, rho' h, rho'' h^2 (h = node spacing)
            let h = 1.0 / (nodes - 1) as f64;
            for (r, &tau) in v.taus.iter().enumerate() {
                let bs = knots.basis_at(tau);
                let (d1, d2) = node_derivatives(&v.states[r], &v.controls[r], v.duration_s, g);
                let target = [[v.states[r][0], v.states[r][1], v.states[r][2]], d1, d2];
                for (d, tg) in target.iter().enumerate() {
                    let w = h.powi(d as i32);
                    let row = 3 * r + d;
                    for c in 0..3 {
                        rhs[(row, c)] = w * tg[c];
                    }
                    for i in 0..4 {
                        let idx = bs.first + i;
                        let nb = w * bs.n[d][i];
                        match fixed[idx] {
                            Some(p) => {
                                for c in 0..3 {
                                    rhs[(row, c)] -= nb * p[c];
                                }
                            }
                            None => a[(row, col(idx).expect("free"))] += nb,
                        }
                    }
                }
            }
            let ata = a.transpose() * &a;
            let atb = a.transpose() * rhs;
            let sol = nalgebra::Cholesky::new(ata)
                .expect("fit_trajectories: at least m distinct nodes needed")
                .solve(&atb);
            let cps = (0..m)
                .map(|i| match fixed[i] {
                    Some(p) => p,
                    None => {
                        let k = col(i).expect("free");
                        [sol[(k, 0)], sol[(k, 1)], sol[(k, 2)]]
                    }
                })
                .collect();
            Trajectory {
                name: v.name.clone(),
                duration: v.duration_s,
                spline: Spline::new(cps),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flatness::{dynamics, Controls};

    #[test]
    fn generic_dynamics_agree_with_flatness_dynamics() {
        let x = [1000.0, -2000.0, 3000.0, 210.0, 0.1, -2.0];
        let u = [0.9, 0.2, -0.3];
        let a = dynamics_s(&x, &u, 9.81);
        let b = dynamics(
            &x,
            &Controls {
                a: u[0],
                n_x: u[1],
                b: u[2],
            },
            9.81,
        );
        for i in 0..6 {
            assert!((a[i] - b[i]).abs() <= 1e-12 * b[i].abs().max(1.0));
        }
    }

    #[test]
    fn node_derivatives_of_a_spline_state_match_the_spline() {
        // A curved spline: the flatness map gives state and controls; the
        // node derivatives must give back rho' and rho''.
        let cps: Vec<[f64; 3]> = (0..10)
            .map(|i| {
                let t = i as f64;
                [t * 3000.0, (t * 0.6).sin() * 2000.0, 2000.0 + 40.0 * t * t]
            })
            .collect();
        let traj = Trajectory {
            name: "A".into(),
            duration: 150.0,
            spline: Spline::new(cps),
        };
        for &tau in &[0.0, 0.3, 1.0] {
            let s = traj.state(tau, 9.81);
            let st = [s.pos[0], s.pos[1], s.pos[2], s.v, s.gamma, s.psi];
            let (d1, d2) = node_derivatives(&st, &[s.a, s.n_x, s.b], 150.0, 9.81);
            let p = traj.spline.eval(tau);
            for c in 0..3 {
                assert!((d1[c] - p.d1[c]).abs() < 1e-6 * p.d1[c].abs().max(1.0));
                assert!((d2[c] - p.d2[c]).abs() < 1e-6 * p.d2[c].abs().max(1.0));
            }
        }
    }

    /// The defect's Hessian by its node blocks equals the one by dual
    /// numbers of all 19 variables, to rounding.
    #[test]
    fn the_defect_hessian_by_node_blocks_matches_dual_numbers() {
        use crate::declare::tests::{assert_same_hessian, pseudo, seeded};
        let mut seed = seeded(11);
        let mut next = || pseudo(&mut seed);
        let term = DefectTerm { h: 0.01, g: 9.81 };
        for _ in 0..20 {
            // scaled node variables: km, 100 m/s, rad, g; T in 100 s
            let node = |next: &mut dyn FnMut() -> f64| -> [f64; 9] {
                [
                    10.0 * next(),
                    10.0 * next(),
                    1.0 + 5.0 * next(),
                    1.5 + next(),
                    0.6 * (next() - 0.5),
                    6.0 * (next() - 0.5),
                    1.0 + next() - 0.5,
                    0.4 * (next() - 0.5),
                    next() - 0.5,
                ]
            };
            let (a, b) = (node(&mut next), node(&mut next));
            let mut x = [0.0; 19];
            x[..9].copy_from_slice(&a);
            x[9..18].copy_from_slice(&b);
            x[18] = 1.0 + next();
            let w: Vec<f64> = (0..6).map(|_| next() - 0.4).collect();
            let (mut fast, mut dual) = ([[0.0; 19]; 19], [[0.0; 19]; 19]);
            assert!(term.hessian(&x, &w, &mut fast));
            ctp_autodiff::dual_hessian(&term, &x, &w, &mut dual);
            assert_same_hessian(&fast, &dual, "defect");
        }
    }
}
