//! The paper's pipeline as types: Problem 1 (true-time OCP) ->
//! Problem 2 (virtual time, eq 22) -> Problem 3 (flat output space,
//! eqs 27-31) -> Problem 4 (the NLP on control points and durations, eq 36).
//!
//! Each transformation is a function (`Problem1::to_virtual_time`,
//! `Problem2::to_flat_outputs`, `Problem3::discretize`), and each problem
//! carries what its statement needs: Problem 1 and 2 their dynamics,
//! Problem 3 the flatness map, Problem 4 the decision-variable layout and
//! the builder of the sparse NLP.

use crate::bspline::{BasisAt, Knots, Spline, SplinePoint};
use crate::flatness::{dynamics, flat_state, Controls, FlatState, State};
use crate::mission::{Discretization, Mission, Timing};
use crate::scaling::{KM, SPEED, TIME};
use crate::terms::*;
use ctp_autodiff::{BuildError, Problem, ProblemBuilder, RowSpec, VarSpec};
use thiserror::Error;

/// Errors building the NLP.
#[derive(Debug, Error)]
pub enum ModelError {
    /// The term framework rejected the problem.
    #[error("building the NLP: {0}")]
    Build(#[from] BuildError),
    /// The discretization cannot represent the problem.
    #[error("discretization: {0}")]
    Discretization(String),
    /// A start trajectory does not fit the layout.
    #[error("start trajectory: {0}")]
    Start(String),
    /// An extension failed.
    #[error("extension `{name}`: {reason}")]
    Extension {
        /// Extension name.
        name: String,
        /// What went wrong.
        reason: String,
    },
}

/// Kinds of path-constraint terms, as bit masks.
pub mod kinds {
    /// Area bounds.
    pub const AREA: u8 = 1;
    /// Table 1 limits.
    pub const ENVELOPE: u8 = 2;
    /// Threats.
    pub const THREATS: u8 = 4;
    /// No-fly zones.
    pub const NOFLY: u8 = 8;
    /// All of them.
    pub const ALL: u8 = 15;
}

/// Problem 1 (CTP-OCP, eqs 13-18): states x = (x, y, h, v, gamma, psi),
/// controls u = (mu, n_x, n_h) in true time t in [0, T_j], free T_j.
#[derive(Clone, Debug)]
pub struct Problem1 {
    /// The mission (constraints, objective data).
    pub mission: Mission,
}

impl Problem1 {
    /// State the mission as Problem 1.
    pub fn new(mission: Mission) -> Self {
        Self { mission }
    }
    /// Eqs (14)-(15): `xdot = f(x, u)`.
    pub fn dynamics(&self, x: &State, u: &Controls) -> State {
        dynamics(x, u, self.mission.g)
    }
    /// Eq (19)-(22): change the independent variable to tau = t / T.
    pub fn to_virtual_time(self) -> Problem2 {
        Problem2 {
            mission: self.mission,
        }
    }
}

/// Problem 2 (CTP-OCP-VTD, eq 22): the same mission in virtual time
/// tau in [0, 1], with `x' = T f(x, u)` and `T' = 0`.
#[derive(Clone, Debug)]
pub struct Problem2 {
    /// The mission.
    pub mission: Mission,
}

impl Problem2 {
    /// Eq (22): `dx/dtau = T f(x, u)`.
    pub fn dynamics(&self, x: &State, u: &Controls, t: f64) -> State {
        dynamics(x, u, self.mission.g).map(|d| d * t)
    }
    /// Eqs (27)-(31): states and controls become functions of the flat
    /// output rho(tau) = (x, y, h) and T.
    pub fn to_flat_outputs(self) -> Problem3 {
        Problem3 {
            mission: self.mission,
        }
    }
}

/// Problem 3 (eqs 27-31): decision functions are the flat outputs
/// rho_j(tau) and durations T_j; all states and controls come from the
/// flatness map, so the dynamics hold identically.
#[derive(Clone, Debug)]
pub struct Problem3 {
    /// The mission.
    pub mission: Mission,
}

impl Problem3 {
    /// The flatness map at a spline point (SI).
    pub fn state(&self, pt: &SplinePoint<f64>, t: f64) -> FlatState<f64> {
        flat_state(pt, t, self.mission.g)
    }
    /// Eqs (32)-(36): B-spline flat outputs with `m` control points and
    /// constraints on `N_c + 1` collocation points.
    pub fn discretize(self, d: Discretization) -> Result<Problem4, ModelError> {
        Problem4::new(self.mission, d)
    }
}

/// One vehicle's trajectory: flat output spline (metres) and duration (s).
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// Vehicle name.
    pub name: String,
    /// Duration T, s.
    pub duration: f64,
    /// rho(tau).
    pub spline: Spline,
}

impl Trajectory {
    /// State and controls at virtual time `tau`.
    pub fn state(&self, tau: f64, g: f64) -> FlatState<f64> {
        flat_state(&self.spline.eval(tau), self.duration, g)
    }
}

/// Something that adds its own terms to Problem 4 (a new cost or
/// constraint) without touching the framework; see `examples/`.
pub trait Extension: Send + Sync {
    /// Name for error messages.
    fn name(&self) -> &str;
    /// Add terms using the layout in `ctx`.
    fn add_terms(&self, ctx: &BuildContext<'_>, b: &mut ProblemBuilder) -> Result<(), String>;
}

/// Where things are in the NLP, for terms (built-in or extensions).
pub struct BuildContext<'a> {
    /// The mission.
    pub mission: &'a Mission,
    /// Knot layout (shared by all vehicles).
    pub knots: &'a Knots,
    /// Collocation intervals of this build.
    pub n_c: usize,
    /// Path-constraint points per vehicle: `(tau, kinds)` for the
    /// collocation grid (all kinds) plus refinement points (the kinds
    /// violated there), see [`kinds`].
    pub path_points: &'a [Vec<(f64, u8)>],
    /// First variable index of each vehicle.
    pub base: &'a [usize],
    /// The start point (scaled) the NLP is built around.
    pub start: &'a [Trajectory],
}

impl BuildContext<'_> {
    /// Variable index of control point `i`, coordinate `c` of vehicle `j`.
    pub fn cp_var(&self, j: usize, i: usize, c: usize) -> usize {
        self.base[j] + 3 * i + c
    }
    /// Variable index of T_j.
    pub fn t_var(&self, j: usize) -> usize {
        self.base[j] + 3 * self.knots.num_control_points()
    }
    /// Basis at `tau` and the 12 variables of the four control points there.
    pub fn point_vars(&self, j: usize, tau: f64) -> (BasisAt, [usize; 12]) {
        let b = self.knots.basis_at(tau);
        (
            b,
            std::array::from_fn(|k| self.cp_var(j, b.first + k / 3, k % 3)),
        )
    }
    /// Same plus T_j as variable 12.
    pub fn point_vars_t(&self, j: usize, tau: f64) -> (BasisAt, [usize; 13]) {
        let (b, v) = self.point_vars(j, tau);
        (
            b,
            std::array::from_fn(|k| if k < 12 { v[k] } else { self.t_var(j) }),
        )
    }
}

/// Problem 4 (eq 36): the NLP on B-spline control points and durations.
///
/// Variables per vehicle j (in this order): the m control points
/// `UCAV.P[i].{x,y,h}` in km, then `UCAV.T` in units of 100 s.
pub struct Problem4 {
    /// The mission.
    pub mission: Mission,
    /// Discretization (its `collocation_intervals` is the grid in use).
    pub discretization: Discretization,
    knots: Knots,
    /// Extra path-constraint points per vehicle (fine-grid refinement):
    /// `(tau, kinds)`, see [`kinds`].
    pub extra_points: Vec<Vec<(f64, u8)>>,
    extensions: Vec<Box<dyn Extension>>,
    /// Collision rows are kept where the start is closer than
    /// `safety_radius + separation_margin` (m); default 3000 m.
    pub separation_margin: f64,
}

impl Problem4 {
    /// The collision rows `(early, late, n)` a build around `traj` holds:
    /// every pair j < k and common time `t_n = n T_early / N_c` at which the
    /// two are closer than `safety_radius + margin` along `traj`. Rows
    /// farther apart cannot become active unless the solve moves them by
    /// about `margin`; the pipeline re-checks after each solve and rebuilds
    /// with the rows that came within reach (and the final fine-grid check
    /// covers every time). `margin = inf` keeps every row.
    pub fn separation_rows(&self, traj: &[Trajectory], margin: f64) -> Vec<(usize, usize, usize)> {
        let ms = &self.mission;
        let n_c = self.discretization.collocation_intervals;
        let ranks = ms.timing.ranks(ms.vehicles.len());
        let mut rows = Vec::new();
        for j in 0..ms.vehicles.len() {
            for k in j + 1..ms.vehicles.len() {
                let (e, l) = if ranks[k] < ranks[j] { (k, j) } else { (j, k) };
                for n in 0..=n_c {
                    let frac = n as f64 / n_c as f64;
                    let pe = traj[e].spline.eval(frac).p;
                    let tl = (frac * traj[e].duration / traj[l].duration).min(1.0);
                    let pl = traj[l].spline.eval(tl).p;
                    let d = dist3(&pe, &pl);
                    if d.is_nan() || d < ms.safety_radius + margin {
                        rows.push((e, l, n));
                    }
                }
            }
        }
        rows
    }

    /// Lay out the NLP.
    pub fn new(mission: Mission, d: Discretization) -> Result<Self, ModelError> {
        let m = d.control_points;
        if m < 4 {
            return Err(ModelError::Discretization(format!(
                "control_points = {m}: a cubic B-spline needs at least 4"
            )));
        }
        if mission.vehicles.len() > 1 && m < SEP_WINDOW {
            return Err(ModelError::Discretization(format!(
                "control_points = {m}: collision terms need at least {SEP_WINDOW}"
            )));
        }
        if d.collocation_intervals == 0 {
            return Err(ModelError::Discretization(
                "collocation_intervals must be >= 1".into(),
            ));
        }
        let nv = mission.vehicles.len();
        Ok(Self {
            mission,
            knots: Knots::new(m),
            discretization: d,
            extra_points: vec![Vec::new(); nv],
            extensions: Vec::new(),
            separation_margin: 3000.0,
        })
    }

    /// Add a user term provider.
    pub fn add_extension(&mut self, e: Box<dyn Extension>) {
        self.extensions.push(e);
    }

    /// Use `n_c` collocation intervals (multiresolution).
    pub fn set_collocation(&mut self, n_c: usize) {
        self.discretization.collocation_intervals = n_c;
    }

    /// Knot layout.
    pub fn knots(&self) -> &Knots {
        &self.knots
    }

    /// Number of variables per vehicle.
    pub fn vars_per_vehicle(&self) -> usize {
        3 * self.knots.num_control_points() + 1
    }

    /// The first guess of MODEL.md: the B-spline of the straight line from
    /// the IP to the AAR centre, T = length / initial speed.
    pub fn initial_guess(&self) -> Vec<Trajectory> {
        let m = self.knots.num_control_points();
        self.mission
            .vehicles
            .iter()
            .map(|v| {
                let len = dist3(&v.ip, &v.aar_center);
                Trajectory {
                    name: v.name.clone(),
                    duration: len / v.speed,
                    spline: Spline::straight_line(v.ip, v.aar_center, m),
                }
            })
            .collect()
    }

    /// Scaled NLP point of trajectories.
    pub fn encode(&self, traj: &[Trajectory]) -> Result<Vec<f64>, ModelError> {
        let m = self.knots.num_control_points();
        if traj.len() != self.mission.vehicles.len() {
            return Err(ModelError::Start(format!(
                "{} trajectories for {} vehicles",
                traj.len(),
                self.mission.vehicles.len()
            )));
        }
        let mut x = Vec::with_capacity(traj.len() * self.vars_per_vehicle());
        for t in traj {
            if t.spline.control_points.len() != m {
                return Err(ModelError::Start(format!(
                    "{} has {} control points, the model {m}",
                    t.name,
                    t.spline.control_points.len()
                )));
            }
            for p in &t.spline.control_points {
                x.extend(p.iter().map(|c| c / KM));
            }
            x.push(t.duration / TIME);
        }
        Ok(x)
    }

    /// Trajectories of a scaled NLP point.
    pub fn decode(&self, x: &[f64]) -> Vec<Trajectory> {
        let m = self.knots.num_control_points();
        let nv = self.vars_per_vehicle();
        self.mission
            .vehicles
            .iter()
            .enumerate()
            .map(|(j, v)| {
                let b = j * nv;
                let cps = (0..m)
                    .map(|i| std::array::from_fn(|c| x[b + 3 * i + c] * KM))
                    .collect();
                Trajectory {
                    name: v.name.clone(),
                    duration: x[b + 3 * m] * TIME,
                    spline: Spline::new(cps),
                }
            })
            .collect()
    }

    /// Path-constraint points of vehicle j, sorted: the collocation grid
    /// (all kinds) merged with the refinement points.
    pub fn path_points(&self, j: usize) -> Vec<(f64, u8)> {
        let n_c = self.discretization.collocation_intervals;
        let mut t: Vec<(f64, u8)> = (0..=n_c)
            .map(|n| (n as f64 / n_c as f64, kinds::ALL))
            .collect();
        t.extend(self.extra_points[j].iter().copied());
        t.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut out: Vec<(f64, u8)> = Vec::with_capacity(t.len());
        for (tau, k) in t {
            match out.last_mut() {
                Some(last) if (last.0 - tau).abs() < 1e-12 => last.1 |= k,
                _ => out.push((tau, k)),
            }
        }
        out
    }

    /// Add refinement points; returns how many (tau, kind) pairs were new.
    pub fn add_points(&mut self, j: usize, points: &[(f64, u8)]) -> usize {
        let have = self.path_points(j);
        let mut new = 0;
        for &(tau, k) in points {
            let present = have
                .iter()
                .find(|p| (p.0 - tau).abs() < 1e-12)
                .map_or(0, |p| p.1);
            let missing = k & !present;
            if missing != 0 {
                self.extra_points[j].push((tau, missing));
                new += missing.count_ones() as usize;
            }
        }
        new
    }

    /// Build the sparse NLP around `start` (which also sets the windows of
    /// the collision terms and the starting point).
    pub fn build(&self, start: &[Trajectory]) -> Result<Problem, ModelError> {
        let ms = &self.mission;
        let m = self.knots.num_control_points();
        let n_c = self.discretization.collocation_intervals;
        let nvv = self.vars_per_vehicle();
        let x0 = self.encode(start)?;
        let mut b = ProblemBuilder::new();
        let base: Vec<usize> = (0..ms.vehicles.len()).map(|j| j * nvv).collect();
        for (j, v) in ms.vehicles.iter().enumerate() {
            for i in 0..m {
                for (c, ax) in ["x", "y", "h"].iter().enumerate() {
                    b.add_var(VarSpec {
                        name: format!("{}.P[{i}].{ax}", v.name),
                        lo: f64::NEG_INFINITY,
                        hi: f64::INFINITY,
                        start: x0[base[j] + 3 * i + c],
                    });
                }
            }
            // T is positive: it cannot beat the straight line at v_max to the
            // nearest corner of the AAR box; 10 Gamma is far beyond any use.
            let hw = ms.release.half_widths;
            let reach = (dist3(&v.ip, &v.aar_center)
                - (hw[0] * hw[0] + hw[1] * hw[1] + hw[2] * hw[2]).sqrt())
            .max(0.0);
            let t_lo = (reach / ms.limits.v[1]).max(1.0);
            b.add_var(VarSpec {
                name: format!("{}.T", v.name),
                lo: t_lo / TIME,
                hi: 10.0 * v.gamma_s / TIME,
                start: x0[base[j] + 3 * m].clamp(t_lo / TIME, 10.0 * v.gamma_s / TIME),
            });
        }
        let path_points: Vec<Vec<(f64, u8)>> = (0..ms.vehicles.len())
            .map(|j| self.path_points(j))
            .collect();
        let ctx = BuildContext {
            mission: ms,
            knots: &self.knots,
            n_c,
            path_points: &path_points,
            base: &base,
            start,
        };
        let lim = &ms.limits;
        let radars = ms.radar_models();
        for (j, v) in ms.vehicles.iter().enumerate() {
            let name = &v.name;
            for &(tau, kind) in &path_points[j] {
                let on_grid = (tau * n_c as f64 - (tau * n_c as f64).round()).abs() < 1e-9;
                let tag = if on_grid {
                    format!("{}", (tau * n_c as f64).round() as usize)
                } else {
                    format!("tau={tau:.6}")
                };
                let (basis, v12) = ctx.point_vars(j, tau);
                let (_, v13) = ctx.point_vars_t(j, tau);
                let [area, envelope, threats, nofly] = path_row_specs(ms, name, &tag);
                if kind & kinds::AREA != 0 {
                    b.add_constraint(format!("{name}.area[{tag}]"), AreaTerm { basis }, v12, area);
                }
                if kind & kinds::ENVELOPE != 0 {
                    let term = EnvelopeTerm {
                        basis,
                        g: ms.g,
                        mu: lim.mu,
                    };
                    b.add_linear_constraint(format!("{name}.envelope[{tag}]"), term, v13, envelope);
                }
                if kind & kinds::THREATS != 0 && !ms.threats.is_empty() {
                    let centers = ms.threats.iter().map(|t| t.center).collect();
                    let term = ThreatTerm { basis, centers };
                    b.add_linear_constraint(format!("{name}.threats[{tag}]"), term, v12, threats);
                }
                if kind & kinds::NOFLY != 0 && !ms.no_fly_zones.is_empty() {
                    let centers = ms.no_fly_zones.iter().map(|z| z.center).collect();
                    let term = NoFlyTerm { basis, centers };
                    b.add_linear_constraint(format!("{name}.nofly[{tag}]"), term, v12, nofly);
                }
            }
            // initial conditions
            let (basis0, v0) = ctx.point_vars_t(j, 0.0);
            let rows = InitialTerm::ROWS
                .iter()
                .map(|r| RowSpec::eq(format!("{name}.initial.{r}"), 0.0))
                .collect();
            b.add_constraint(
                format!("{name}.initial"),
                InitialTerm {
                    basis: basis0,
                    g: ms.g,
                    position: v.ip,
                    speed: v.speed,
                    gamma: v.gamma,
                    heading: v.heading,
                    controls: v.controls,
                },
                v0,
                rows,
            );
            // terminal conditions
            let (basis1, v1) = ctx.point_vars_t(j, 1.0);
            let r = &ms.release;
            let tol = [
                r.half_widths[0] / KM,
                r.half_widths[1] / KM,
                r.half_widths[2] / KM,
                r.tol_speed / SPEED,
                r.tol_gamma,
                r.tol_heading,
            ];
            let rows = TerminalTerm::ROWS
                .iter()
                .zip(tol)
                .map(|(n, t)| RowSpec::range(format!("{name}.terminal.{n}"), -t, t))
                .collect();
            b.add_constraint(
                format!("{name}.terminal"),
                TerminalTerm {
                    basis: basis1,
                    g: ms.g,
                    aar_center: v.aar_center,
                    target: [v.target[0], v.target[1]],
                    release_speed: r.speed,
                    release_gamma: r.gamma,
                },
                v1,
                rows,
            );
            // objective
            let [wt, wr, wd] = ms.weights;
            b.add_objective(
                format!("{name}.J_t"),
                TimeCost {
                    weight: wt,
                    gamma_s: v.gamma_s,
                },
                [ctx.t_var(j)],
            );
            if !radars.is_empty() && wr != 0.0 {
                for n in 0..=n_c {
                    let tau = n as f64 / n_c as f64;
                    let w = if n == 0 || n == n_c { 0.5 } else { 1.0 } / n_c as f64;
                    let (basis, v12) = ctx.point_vars(j, tau);
                    b.add_linear_objective(
                        format!("{name}.J_prd[{n}]"),
                        RadarCost {
                            basis,
                            weight: wr * w,
                            radars: radars.clone(),
                        },
                        v12,
                    );
                }
            }
            if wd != 0.0 {
                b.add_linear_objective(
                    format!("{name}.J_dest"),
                    DamageCost {
                        basis: basis1,
                        g: ms.g,
                        weight: wd,
                        weapon: ms.weapon_for(j),
                    },
                    v1,
                );
            }
        }
        // timing (eq 8)
        add_timing_rows(&mut b, ms, |j| ctx.t_var(j));
        // collision avoidance at common true times (eq 7), for the pairs and
        // times that are within reach (see `separation_rows`)
        for (e, l, n) in self.separation_rows(start, self.separation_margin) {
            let (j, k) = (e.min(l), e.max(l));
            let pair = format!(
                "separation[{},{}]",
                ms.vehicles[j].name, ms.vehicles[k].name
            );
            let ratio = start[e].duration / start[l].duration;
            let frac = n as f64 / n_c as f64;
            let (early, ve) = ctx.point_vars(e, frac);
            let first = SeparationTerm::window_for(&self.knots, frac * ratio);
            let mut vars = [0usize; 32];
            vars[..12].copy_from_slice(&ve);
            vars[12] = ctx.t_var(e);
            for q in 0..18 {
                vars[13 + q] = ctx.cp_var(l, first + q / 3, q % 3);
            }
            vars[31] = ctx.t_var(l);
            b.add_linear_constraint(
                format!("{pair}[{n}]"),
                SeparationTerm {
                    early,
                    frac,
                    late_knots: self.knots.clone(),
                    late_first: first,
                },
                vars,
                vec![RowSpec::ge(format!("{pair}[{n}]"), ms.safety_radius / KM)],
            );
        }
        for ext in &self.extensions {
            ext.add_terms(&ctx, &mut b)
                .map_err(|reason| ModelError::Extension {
                    name: ext.name().to_string(),
                    reason,
                })?;
        }
        Ok(b.build()?)
    }
}

/// Row specs of the path constraints of vehicle `name` at the point tagged
/// `tag`: `[area, envelope (Table 1), threats, no-fly zones]`, in the order
/// the terms produce their rows. Shared by Problem 4 and the collocation
/// transcription.
pub fn path_row_specs(ms: &Mission, name: &str, tag: &str) -> [Vec<RowSpec>; 4] {
    let area = vec![
        RowSpec::range(
            format!("{name}.area.x[{tag}]"),
            ms.area[0][0] / KM,
            ms.area[0][1] / KM,
        ),
        RowSpec::range(
            format!("{name}.area.y[{tag}]"),
            ms.area[1][0] / KM,
            ms.area[1][1] / KM,
        ),
    ];
    let envelope = EnvelopeTerm::ROWS
        .iter()
        .zip(envelope_bounds(&ms.limits))
        .map(|(r, (lo, hi))| RowSpec::range(format!("{name}.{r}[{tag}]"), lo, hi))
        .collect();
    let threats = ms
        .threats
        .iter()
        .map(|t| RowSpec::ge(format!("{name}.threat.{}[{tag}]", t.name), t.radius / KM))
        .collect();
    let nofly = ms
        .no_fly_zones
        .iter()
        .map(|z| RowSpec::ge(format!("{name}.nofly.{}[{tag}]", z.name), z.radius / KM))
        .collect();
    [area, envelope, threats, nofly]
}

/// The timing rows of eq (8) on the duration variables `t_var(j)`:
/// simultaneous `T_j - T_1 = 0`, or for consecutive vehicles of a sequence
/// `T_next - T_prev = interval` (tight) or `>= interval`. Shared by Problem 4
/// and the collocation transcription.
pub fn add_timing_rows(b: &mut ProblemBuilder, ms: &Mission, t_var: impl Fn(usize) -> usize) {
    let pairs: Vec<(usize, usize)> = match &ms.timing {
        Timing::Simultaneous => (1..ms.vehicles.len()).map(|j| (0, j)).collect(),
        Timing::Sequence { order, .. } => order.windows(2).map(|w| (w[0], w[1])).collect(),
    };
    for (a, c) in pairs {
        let nm = format!("timing[{},{}]", ms.vehicles[a].name, ms.vehicles[c].name);
        let row = match &ms.timing {
            Timing::Simultaneous => RowSpec::eq(nm.clone(), 0.0),
            Timing::Sequence {
                interval,
                tight: true,
                ..
            } => RowSpec::eq(nm.clone(), interval / TIME),
            Timing::Sequence {
                interval,
                tight: false,
                ..
            } => RowSpec::ge(nm.clone(), interval / TIME),
        };
        b.add_constraint(nm, TimingTerm, [t_var(a), t_var(c)], vec![row]);
    }
}

/// Euclidean distance in 3-D.
pub fn dist3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}
