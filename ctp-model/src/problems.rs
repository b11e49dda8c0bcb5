//! The paper's pipeline as types: Problem 1 (true-time OCP) ->
//! Problem 2 (virtual time, eq 22) -> Problem 3 (flat output space,
//! eqs 27-31) -> Problem 4 (the NLP on control points and durations, eq 36).
//!
//! Each transformation is a function (`Problem1::to_virtual_time`,
//! `Problem2::to_flat_outputs`, `Problem3::discretize`; the collocation
//! baseline's `Problem2::to_collocation` is defined with it, in
//! [`crate::collocation`]), and each problem
//! carries what its statement needs: Problem 1 and 2 their dynamics,
//! Problem 3 the flatness map, Problem 4 the decision-variable layout and
//! the builder of the sparse NLP. The types both transcriptions share
//! ([`Trajectory`], [`ModelError`], [`duration_bounds`]) live in
//! [`crate::trajectory`] and are re-exported here.

use crate::bspline::{Knots, Spline, SplinePoint};
use crate::declare::{
    add_duration_terms, pair_label, pair_row_specs, place_tag, row_name, vehicle_row_specs,
    window_span, Kind, PairPlace, TermSet, SEP_WINDOW,
};
use crate::flatness::{dynamics, flat_state, Controls, FlatState, State};
pub use crate::geometry::dist3;
use crate::mission::{Discretization, Mission};
use crate::scaling::{KM, TIME};
pub use crate::trajectory::{duration_bounds, ModelError, Trajectory};
use ctp_autodiff::{Problem, ProblemBuilder, Select, VarSpec};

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

/// A pairwise point: term `term` of the pair `(j, k)` (`j < k`) at the
/// common true time `frac * T_early` (refinement adds them between the
/// collocation times).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairPoint {
    /// Index of the pairwise term in [`TermSet::pair`].
    pub term: usize,
    /// First vehicle.
    pub j: usize,
    /// Second vehicle.
    pub k: usize,
    /// `t / T_early`.
    pub frac: f64,
}

/// A path refinement row: `(tau, index of a path term in terms.vehicle,
/// index of the row in the term's rows)`.
pub type RefinementRow = (f64, usize, usize);

/// A path point of a build: `tau`, and `None` on the collocation grid
/// (every row of every path term) or `Some((term, rows))` at a refinement
/// point (those rows of that term, increasing).
pub type PathPoint = (f64, Option<(usize, Vec<usize>)>);

/// Problem 4 (eq 36): the NLP on B-spline control points and durations.
///
/// Variables per vehicle j (in this order): the m control points
/// `UCAV.P[i].{x,y,h}` in km, then `UCAV.T` in units of 100 s. Rows and
/// costs come from the declared terms ([`TermSet`]): the mission's
/// built-in terms ([`crate::builtin::mission_terms`]) and the user's.
pub struct Problem4 {
    /// The mission.
    pub mission: Mission,
    /// Discretization (its `collocation_intervals` is the grid in use).
    pub discretization: Discretization,
    /// Each vehicle's knot vector on its `m` control points: the uniform
    /// one of MODEL.md unless set ([`Problem4::set_knots`]; a re-plan
    /// solves on the parent's exact remainder's knots).
    knots: Vec<Knots>,
    /// Every term of the NLP.
    pub terms: TermSet,
    /// Refinement rows per vehicle: `(tau, index of a path term in
    /// terms.vehicle, index of the row in the term's rows)`.
    pub extra_points: Vec<Vec<RefinementRow>>,
    /// Refinement points of pairwise terms.
    pub extra_pair_points: Vec<PairPoint>,
    /// Screening margin (m), default 3000 m: pairwise rows are kept where
    /// the start is closer than the term's reach plus this margin, and path
    /// terms that declare a screening distance (obstacles) where the start
    /// is closer than this to their boundary. `inf` keeps every row.
    pub separation_margin: f64,
}

impl Problem4 {
    /// Lay out the NLP with the mission's built-in terms.
    pub fn new(mission: Mission, d: Discretization) -> Result<Self, ModelError> {
        let m = d.control_points;
        if m < 4 {
            return Err(ModelError::Discretization(format!(
                "control_points = {m}: a cubic B-spline needs at least 4"
            )));
        }
        if mission.vehicles.len() > 1 && m < SEP_WINDOW {
            return Err(ModelError::Discretization(format!(
                "control_points = {m}: with two or more vehicles the collision terms need at least {SEP_WINDOW}"
            )));
        }
        if d.collocation_intervals == 0 {
            return Err(ModelError::Discretization(
                "collocation_intervals must be >= 1".into(),
            ));
        }
        let nv = mission.vehicles.len();
        let terms = crate::builtin::mission_terms(&mission);
        Ok(Self {
            mission,
            knots: vec![Knots::new(m); nv],
            discretization: d,
            terms,
            extra_points: vec![Vec::new(); nv],
            extra_pair_points: Vec::new(),
            separation_margin: 3000.0,
        })
    }

    /// Add user terms (after the built-in ones). Term names must be
    /// unique.
    pub fn add_terms(&mut self, t: TermSet) -> Result<(), ModelError> {
        let mut names = self.terms.names();
        for n in t.names() {
            if names.contains(&n) {
                return Err(ModelError::Term {
                    name: n,
                    reason: "a term of this name exists already".into(),
                });
            }
            names.push(n);
        }
        self.terms.extend(t);
        Ok(())
    }

    /// Use `n_c` collocation intervals (multiresolution).
    pub fn set_collocation(&mut self, n_c: usize) {
        self.discretization.collocation_intervals = n_c;
    }

    /// Vehicle `j`'s knot layout.
    pub fn knots(&self, j: usize) -> &Knots {
        &self.knots[j]
    }

    /// Whether every vehicle is on the uniform knots of MODEL.md.
    pub fn uniform_knots(&self) -> bool {
        self.knots.iter().all(Knots::is_uniform)
    }

    /// Solve vehicle `j` on the knot vector `knots` (any clamped cubic
    /// vector on the problem's number of control points): its rows and
    /// windows evaluate its spline on these knots.
    pub fn set_knots(&mut self, j: usize, knots: Knots) -> Result<(), ModelError> {
        let m = self.num_control_points();
        if knots.num_control_points() != m {
            return Err(ModelError::Discretization(format!(
                "{}: a knot vector of {} control points, the model has {m}",
                self.mission.vehicles[j].name,
                knots.num_control_points()
            )));
        }
        self.knots[j] = knots;
        Ok(())
    }

    /// Put each vehicle on the knots of its trajectory in `traj` (the
    /// mission's order), as [`Problem4::set_knots`].
    pub fn set_knots_of(&mut self, traj: &[Trajectory]) -> Result<(), ModelError> {
        for (j, t) in traj.iter().enumerate().take(self.knots.len()) {
            self.set_knots(j, t.spline.knots.clone())?;
        }
        Ok(())
    }

    /// Control points per vehicle (`m`).
    pub fn num_control_points(&self) -> usize {
        self.discretization.control_points
    }

    /// Number of variables per vehicle.
    pub fn vars_per_vehicle(&self) -> usize {
        3 * self.num_control_points() + 1
    }

    /// The first guess of MODEL.md: the B-spline of the straight line from
    /// the IP to the AAR centre, T = length / initial speed.
    pub fn initial_guess(&self) -> Vec<Trajectory> {
        self.mission
            .vehicles
            .iter()
            .zip(&self.knots)
            .map(|(v, k)| {
                let len = dist3(&v.ip, &v.aar_center);
                Trajectory {
                    name: v.name.clone(),
                    duration: len / v.speed,
                    spline: Spline::straight_line_on(k.clone(), v.ip, v.aar_center),
                }
            })
            .collect()
    }

    /// Scaled NLP point of trajectories.
    pub fn encode(&self, traj: &[Trajectory]) -> Result<Vec<f64>, ModelError> {
        let m = self.num_control_points();
        if traj.len() != self.mission.vehicles.len() {
            return Err(ModelError::Start(format!(
                "{} trajectories for {} vehicles",
                traj.len(),
                self.mission.vehicles.len()
            )));
        }
        let mut x = Vec::with_capacity(traj.len() * self.vars_per_vehicle());
        for (t, k) in traj.iter().zip(&self.knots) {
            if t.spline.control_points.len() != m {
                return Err(ModelError::Start(format!(
                    "{} has {} control points, the model {m}",
                    t.name,
                    t.spline.control_points.len()
                )));
            }
            if t.spline.knots != *k {
                return Err(ModelError::Start(format!(
                    "{} is on other knots than the model's (Problem4::set_knots)",
                    t.name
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
        let m = self.num_control_points();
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
                    spline: Spline {
                        knots: self.knots[j].clone(),
                        control_points: cps,
                    },
                }
            })
            .collect()
    }

    /// Path points of vehicle j, sorted by tau: the collocation grid (every
    /// row of every path term, `None`) and the refinement points, each of
    /// some rows of one term: `Some((term, rows))`, the rows increasing.
    pub fn path_points(&self, j: usize) -> Vec<PathPoint> {
        let n_c = self.discretization.collocation_intervals;
        let mut rows: Vec<(f64, usize, usize)> = self.extra_points[j].clone();
        rows.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut t: Vec<PathPoint> = (0..=n_c).map(|n| (n as f64 / n_c as f64, None)).collect();
        for (tau, k, r) in rows {
            match t.last_mut() {
                Some((t0, Some((k0, rs)))) if *t0 == tau && *k0 == k => rs.push(r),
                _ => t.push((tau, Some((k, vec![r])))),
            }
        }
        t.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        t
    }

    /// Whether vehicle j already has row `row` of path term `term` at `tau`.
    fn has_point(&self, j: usize, tau: f64, term: usize, row: usize) -> bool {
        let n_c = self.discretization.collocation_intervals as f64;
        (tau * n_c - (tau * n_c).round()).abs() < 1e-9
            || self.extra_points[j]
                .iter()
                .any(|&(t, k, r)| k == term && r == row && (t - tau).abs() < 1e-12)
    }

    /// Add refinement rows `(tau, path term, row)`; returns how many were
    /// new.
    pub fn add_points(&mut self, j: usize, points: &[(f64, usize, usize)]) -> usize {
        let mut new = 0;
        for &(tau, k, r) in points {
            if !self.has_point(j, tau, k, r) {
                self.extra_points[j].push((tau, k, r));
                new += 1;
            }
        }
        new
    }

    /// Add pairwise refinement points; returns how many were new.
    pub fn add_pair_points(&mut self, points: &[PairPoint]) -> usize {
        let n_c = self.discretization.collocation_intervals as f64;
        let mut new = 0;
        for p in points {
            let on_grid = (p.frac * n_c - (p.frac * n_c).round()).abs() < 1e-9;
            let have = self.extra_pair_points.iter().any(|q| {
                q.term == p.term && q.j == p.j && q.k == p.k && (q.frac - p.frac).abs() < 1e-12
            });
            if !on_grid && !have {
                self.extra_pair_points.push(*p);
                new += 1;
            }
        }
        new
    }

    /// Earlier and later vehicle of a pair (by the arrival order of the
    /// timing; `j` first when they arrive together).
    pub fn early_late(&self, j: usize, k: usize) -> (usize, usize) {
        let ranks = self.mission.timing.ranks(self.mission.vehicles.len());
        if ranks[k] < ranks[j] {
            (k, j)
        } else {
            (j, k)
        }
    }

    /// The pairwise rows `(term, j, k, frac)` a build around `traj` holds:
    /// every pair term, pair j < k and common time `t = frac T_early` (the
    /// collocation times `n / N_c` and the refinement points) at which the
    /// two are closer than the term's reach plus `margin` along `traj`.
    /// Rows farther apart cannot become active unless the solve moves them
    /// by about `margin`; the pipeline re-checks after each solve and
    /// rebuilds with the rows that came within reach (and the final
    /// fine-grid check covers every time). `margin = inf` keeps every row.
    pub fn pair_rows(&self, traj: &[Trajectory], margin: f64) -> Vec<PairPoint> {
        let nv = self.mission.vehicles.len();
        let n_c = self.discretization.collocation_intervals;
        let mut rows = Vec::new();
        for (ti, term) in self.terms.pair.iter().enumerate() {
            let reach = term.reach() + margin;
            for j in 0..nv {
                for k in j + 1..nv {
                    if !term.applies(j, k) {
                        continue;
                    }
                    let (e, l) = self.early_late(j, k);
                    let mut fracs: Vec<f64> = (0..=n_c).map(|n| n as f64 / n_c as f64).collect();
                    fracs.extend(
                        self.extra_pair_points
                            .iter()
                            .filter(|p| p.term == ti && p.j == j && p.k == k)
                            .map(|p| p.frac),
                    );
                    fracs.sort_by(f64::total_cmp);
                    for frac in fracs {
                        let keep = reach.is_infinite() || {
                            let pe = traj[e].spline.eval(frac).p;
                            let tl = (frac * traj[e].duration / traj[l].duration).min(1.0);
                            let pl = traj[l].spline.eval(tl).p;
                            let d = dist3(&pe, &pl);
                            d.is_nan() || d < reach
                        };
                        if keep {
                            rows.push(PairPoint {
                                term: ti,
                                j,
                                k,
                                frac,
                            });
                        }
                    }
                }
            }
        }
        rows
    }

    /// The screened path rows `(vehicle, term, tau)` of a build around
    /// `traj`: points where a path term that declares a screening distance
    /// ([`crate::declare::VehicleTerm::screen_distance`]) is within
    /// `margin` of becoming active. The pipeline compares this set after
    /// each solve (with half the margin) with the one the NLP was built
    /// with, and rebuilds when an obstacle came within reach.
    pub fn screened_rows(&self, traj: &[Trajectory], margin: f64) -> Vec<(usize, usize, u64)> {
        let mut out = Vec::new();
        for (j, tj) in traj.iter().enumerate().take(self.mission.vehicles.len()) {
            let points = self.path_points(j);
            let states: Vec<_> = points
                .iter()
                .map(|&(tau, _)| tj.at(tau, self.mission.g))
                .collect();
            for (ti, term) in self.terms.vehicle.iter().enumerate() {
                if term.kind() != Kind::Path || !term.applies(j) {
                    continue;
                }
                for ((tau, which), st) in points.iter().zip(&states) {
                    if which.as_ref().is_some_and(|(k, _)| *k != ti) {
                        continue;
                    }
                    let d = term.screen_distance(j, st);
                    if d > f64::NEG_INFINITY && d < margin {
                        out.push((j, ti, tau.to_bits()));
                    }
                }
            }
        }
        out.sort_unstable();
        out.dedup();
        out
    }

    /// Build the sparse NLP around `start` (which also sets the windows of
    /// the pairwise rows and the starting point).
    pub fn build(&self, start: &[Trajectory]) -> Result<Problem, ModelError> {
        self.build_with_pairs(start, &self.pair_rows(start, self.separation_margin))
    }

    /// [`Problem4::build`] with its pairwise rows given: `pairs` are
    /// `self.pair_rows(start, self.separation_margin)` (screened once by a
    /// caller that also keeps them, for [`Problem4::window_misses_of`]).
    pub fn build_with_pairs(
        &self,
        start: &[Trajectory],
        pairs: &[PairPoint],
    ) -> Result<Problem, ModelError> {
        let ms = &self.mission;
        let m = self.num_control_points();
        let n_c = self.discretization.collocation_intervals;
        let nvv = self.vars_per_vehicle();
        let x0 = self.encode(start)?;
        let mut b = ProblemBuilder::new();
        let cp_var = |j: usize, i: usize, c: usize| j * nvv + 3 * i + c;
        let t_var = |j: usize| j * nvv + 3 * m;
        // variables
        for (j, v) in ms.vehicles.iter().enumerate() {
            for i in 0..m {
                for (c, ax) in ["x", "y", "h"].iter().enumerate() {
                    b.add_var(VarSpec {
                        name: format!("{}.P[{i}].{ax}", v.name),
                        lo: f64::NEG_INFINITY,
                        hi: f64::INFINITY,
                        start: x0[cp_var(j, i, c)],
                    });
                }
            }
            let (lo, hi) = duration_bounds(ms, j);
            b.add_var(VarSpec {
                name: format!("{}.T", v.name),
                lo: lo / TIME,
                hi: hi / TIME,
                start: x0[t_var(j)].clamp(lo / TIME, hi / TIME),
            });
        }
        let point_vars = |j: usize, tau: f64| {
            let basis = self.knots[j].basis_at(tau);
            let vars: [usize; 13] = std::array::from_fn(|k| {
                if k < 12 {
                    cp_var(j, basis.first + k / 3, k % 3)
                } else {
                    t_var(j)
                }
            });
            (basis, vars)
        };
        // vehicle terms
        for (j, v) in ms.vehicles.iter().enumerate() {
            let name = &v.name;
            let points = self.path_points(j);
            // the start's state at each path point, for screening
            let states: Vec<_> = points
                .iter()
                .map(|&(tau, _)| start[j].at(tau, ms.g))
                .collect();
            for (ti, term) in self.terms.vehicle.iter().enumerate() {
                if !term.applies(j) {
                    continue;
                }
                let rows = term.rows(j);
                let specs = |place: Option<&str>| vehicle_row_specs(&rows, name, place);
                let label = |place: Option<&str>| row_name(name, term.name(), place);
                match term.kind() {
                    Kind::Path => {
                        for ((tau, which), state) in points.iter().zip(&states) {
                            let tau = *tau;
                            if which.as_ref().is_some_and(|(k, _)| *k != ti) {
                                continue;
                            }
                            let d = term.screen_distance(j, state);
                            if d >= self.separation_margin {
                                continue; // out of reach: screened
                            }
                            let tag = place_tag(tau, n_c);
                            let (basis, vars) = point_vars(j, tau);
                            let kernel = term.flat_kernel(j, basis, tau, ms.g, 1.0, vars);
                            let mut specs = specs(Some(&tag));
                            // a refinement point: the rows it was added for
                            let kernel = match which {
                                Some((_, sel)) if sel.iter().all(|&r| r < rows.len()) => {
                                    specs = sel.iter().map(|&r| specs[r].clone()).collect();
                                    Select::boxed(kernel, sel.clone())
                                        .expect("the rows of a point are increasing and distinct")
                                }
                                Some((_, sel)) => {
                                    return Err(ModelError::Term {
                                        name: term.name().to_string(),
                                        reason: format!(
                                            "refinement rows {sel:?}, the term has {} rows",
                                            rows.len()
                                        ),
                                    })
                                }
                                None => kernel,
                            };
                            b.add_kernel_constraint(label(Some(&tag)), kernel, specs);
                        }
                    }
                    Kind::Initial | Kind::Terminal => {
                        let tau = if term.kind() == Kind::Initial {
                            0.0
                        } else {
                            1.0
                        };
                        let (basis, vars) = point_vars(j, tau);
                        let kernel = term.flat_kernel(j, basis, tau, ms.g, 1.0, vars);
                        b.add_kernel_constraint(label(None), kernel, specs(None));
                    }
                    Kind::RunningCost => {
                        for n in 0..=n_c {
                            let tau = n as f64 / n_c as f64;
                            let w = if n == 0 || n == n_c { 0.5 } else { 1.0 } / n_c as f64;
                            let (basis, vars) = point_vars(j, tau);
                            let kernel = term.flat_kernel(j, basis, tau, ms.g, w, vars);
                            b.add_kernel_objective(label(Some(&n.to_string())), kernel);
                        }
                    }
                    Kind::TerminalCost | Kind::DurationCost => {
                        let (basis, vars) = point_vars(j, 1.0);
                        let kernel = term.flat_kernel(j, basis, 1.0, ms.g, 1.0, vars);
                        b.add_kernel_objective(label(None), kernel);
                    }
                }
            }
        }
        // mission-wide duration terms (timing, eq 8)
        add_duration_terms(&mut b, &self.terms, t_var);
        // pairwise terms at common true times (eq 7), within reach
        for p in pairs.iter().copied() {
            let term = &self.terms.pair[p.term];
            let (e, l) = self.early_late(p.j, p.k);
            let ratio = start[e].duration / start[l].duration;
            let (early, ve) = point_vars(e, p.frac);
            let first = window_for(&self.knots[l], p.frac * ratio);
            let mut vars = [0usize; 32];
            vars[..13].copy_from_slice(&ve);
            for q in 0..18 {
                vars[13 + q] = cp_var(l, first + q / 3, q % 3);
            }
            vars[31] = t_var(l);
            let place = PairPlace {
                pair: (p.j, p.k),
                j_early: e == p.j,
                early,
                frac: p.frac,
                late_knots: self.knots[l].clone(),
                late_first: first,
            };
            let tag = place_tag(p.frac, n_c);
            let pair = pair_label(term.name(), &ms.vehicles[p.j].name, &ms.vehicles[p.k].name);
            let specs = pair_row_specs(&term.rows(p.j, p.k), term.name(), &pair, &tag);
            b.add_kernel_constraint(
                format!("{pair}[{tag}]"),
                term.flat_kernel(place, vars),
                specs,
            );
        }
        Ok(b.build()?)
    }
}

/// Window start (first of six control points) for a later vehicle whose
/// tau is near `tau`.
pub fn window_for(knots: &Knots, tau: f64) -> usize {
    let max_first = knots.num_control_points() - SEP_WINDOW;
    knots.span(tau).saturating_sub(1).min(max_first)
}

/// A pairwise row whose later vehicle, at a trajectory's durations, lies
/// outside the control-point window its build gave it
/// ([`window_for`]): the row evaluates the window's nearest polynomial
/// piece extrapolated, not the later vehicle's true position.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindowMiss {
    /// The row's place.
    pub point: PairPoint,
    /// Spans between the later vehicle's true span and the window's
    /// nearest one.
    pub spans: usize,
    /// Distance (m) between the extrapolated and the true position.
    pub position_error_m: f64,
    /// The row's pair distance (m) minus the true one.
    pub distance_error_m: f64,
    /// The true pair distance (m).
    pub distance_m: f64,
}

impl Problem4 {
    /// The pairwise rows of a build around `start` (windows placed at
    /// `start`'s durations) that `traj` (the same vehicles, other
    /// durations) evaluates outside their window: see [`WindowMiss`]. Rows
    /// whose later vehicle's tau passes 1 (the arrival order swapped) are
    /// not windows' misses and are left out.
    pub fn window_misses(&self, start: &[Trajectory], traj: &[Trajectory]) -> Vec<WindowMiss> {
        self.window_misses_of(&self.pair_rows(start, self.separation_margin), start, traj)
    }

    /// [`Problem4::window_misses`] of the pairwise rows `rows` of a build
    /// around `start` (its `pair_rows(start, separation_margin)`).
    pub fn window_misses_of(
        &self,
        rows: &[PairPoint],
        start: &[Trajectory],
        traj: &[Trajectory],
    ) -> Vec<WindowMiss> {
        let mut out = Vec::new();
        for &p in rows {
            let (e, l) = self.early_late(p.j, p.k);
            let knots = &self.knots[l];
            let first = window_for(knots, p.frac * start[e].duration / start[l].duration);
            let tau = p.frac * traj[e].duration / traj[l].duration;
            if tau > 1.0 {
                // past the later vehicle's end (the order swapped): the
                // last piece extends the path, inside the window or not
                continue;
            }
            let span = knots.span(tau);
            let used = window_span(knots, first, tau);
            if used == span {
                continue;
            }
            let cps = &traj[l].spline.control_points;
            let n = knots.basis_values(used, tau);
            let pos: [f64; 3] =
                std::array::from_fn(|c| (0..4).map(|i| n[i] * cps[used + i][c]).sum());
            let truth = traj[l].spline.eval(tau).p;
            let pe = traj[e].spline.eval(p.frac).p;
            out.push(WindowMiss {
                point: p,
                spans: span.abs_diff(used),
                position_error_m: dist3(&pos, &truth),
                distance_error_m: dist3(&pe, &pos) - dist3(&pe, &truth),
                distance_m: dist3(&pe, &truth),
            });
        }
        out
    }
}
