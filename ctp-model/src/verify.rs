//! Independent verification of a solution: every constraint on a grid finer
//! than the collocation grid, separation on a fine common-time grid, the
//! boundary and timing conditions, the objective recomputed, and the forward
//! integration of eqs (14)-(15) with the recovered controls.
//!
//! Nothing here uses the NLP: it evaluates the declared terms
//! ([`crate::declare`], the same declarations the transcriptions are
//! derived from) in plain `f64` on the trajectories alone, on grids of its
//! own, so it can check files that ctp did not write.
//!
//! The pipeline's refinement scans (where rows go) live here too, longer
//! than the usual file: they read the fine grids through the same helpers
//! as the check (row values once per sample, the continuous minima), so the
//! two judge the same samples.

use crate::certify::{certify_terms, Certificate};
use crate::declare::{
    pair_label, pair_row_name, place_tag, row_name, DynPairTerm, DynVehicleTerm, Kind, Row,
    TermSet, VehicleAt,
};
use crate::flatness::{rk4_step, Controls, State};
use crate::minima::{dips, margin, Dip};
use crate::mission::{Mission, Vehicle};
use crate::problems::{dist3, PairPoint, Problem1, Trajectory};
use crate::scaling::TIME;
use crate::terms::{damage_probability, prd, Radar};
use serde::{Deserialize, Serialize};

/// One checked condition that failed (or the worst of its kind).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Violation {
    /// Constraint name, as in the NLP (`UCAV2.n_h[tau=0.4150]`).
    pub name: String,
    /// Violation in the NLP's scaled units (km, 100 m/s, rad, g).
    pub scaled: f64,
    /// The same for people: value, bound and unit.
    pub detail: String,
}

/// Per-vehicle figures (MODEL.md's figures table).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VehicleFigures {
    /// Name.
    pub name: String,
    /// Arrival time T, s.
    pub arrival_s: f64,
    /// Gamma, s.
    pub gamma_s: f64,
    /// Mean detection probability J_prd (trapezoid on the collocation grid).
    pub mean_detection: f64,
    /// Damage probability 1 - J_dest.
    pub damage: f64,
    /// Largest forward-integration position deviation, m.
    pub integration_deviation_m: f64,
}

/// One vehicle's share of one cost term.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CostPart {
    /// Term name.
    pub term: String,
    /// Vehicle name.
    pub vehicle: String,
    /// Contribution to J (weights included).
    pub value: f64,
}

/// The full report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckReport {
    /// Fine-grid factor used (20).
    pub refinement: usize,
    /// Collocation intervals of the objective's trapezoid rule.
    pub collocation_intervals: usize,
    /// Objective J recomputed.
    pub objective: f64,
    /// Figures per vehicle.
    pub vehicles: Vec<VehicleFigures>,
    /// Minimum pairwise separation, m: the continuous minimum over the
    /// common times (Brent's method between the fine common-time samples
    /// around every sampled local minimum that could be the smallest).
    pub min_separation_m: f64,
    /// The pair at the minimum separation (`None` without pairs).
    #[serde(default)]
    pub min_separation_pair: Option<[String; 2]>,
    /// The common time of the minimum separation, s.
    #[serde(default)]
    pub min_separation_t_s: Option<f64>,
    /// Largest violation over everything checked (scaled units).
    pub max_violation: f64,
    /// Largest forward-integration deviation, m.
    pub max_integration_deviation_m: f64,
    /// The objective by term and vehicle (`J_t`, `J_prd`, `J_dest`, user
    /// costs), in term order.
    #[serde(default)]
    pub objective_terms: Vec<CostPart>,
    /// The terms checked (built-in and user), in order.
    #[serde(default)]
    pub terms: Vec<String>,
    /// Per row of every path and pairwise term: certified on the whole
    /// trajectory (convex hull of the B-spline's Bézier segments, with
    /// subdivision) or judged on the samples and their continuous minima.
    #[serde(default)]
    pub certificates: Vec<Certificate>,
    /// Every violated condition above the tolerance, worst first.
    pub violations: Vec<Violation>,
    /// Tolerance used for `violations` and `holds` (scaled units).
    pub tolerance: f64,
    /// Integration tolerance, m.
    pub integration_tolerance_m: f64,
}

impl CheckReport {
    /// The minimum separation for people: `497.3 m (UCAV1-UCAV2 at t =
    /// 123.45 s)`, or `none (no pairs)`.
    pub fn separation_line(&self) -> String {
        match (&self.min_separation_pair, self.min_separation_t_s) {
            (Some([a, b]), Some(t)) => {
                format!("{:.1} m ({a}-{b} at t = {t:.2} s)", self.min_separation_m)
            }
            _ => "none (no pairs)".into(),
        }
    }
    /// Everything within tolerance.
    pub fn holds(&self) -> bool {
        self.max_violation <= self.tolerance
            && self.max_integration_deviation_m <= self.integration_tolerance_m
            && self.objective.is_finite()
    }
}

/// Options for [`check`].
#[derive(Clone, Debug)]
pub struct CheckOptions {
    /// Fine grid = `refinement * N_c` intervals (MODEL.md: 20).
    pub refinement: usize,
    /// Collocation intervals for the objective's trapezoid (the scenario's).
    pub collocation_intervals: usize,
    /// Tolerance on violations, scaled units.
    pub tolerance: f64,
    /// RK4 step for the forward integration, s.
    pub integration_step_s: f64,
    /// Allowed forward-integration deviation, m.
    pub integration_tolerance_m: f64,
}

impl CheckOptions {
    /// Defaults for a mission: 20x fine grid, tolerance 1e-5 scaled
    /// (1 cm, 1 mm/s, 1e-5 rad, 1e-5 g), RK4 step 0.01 s, 1 m.
    pub fn for_mission(m: &Mission) -> Self {
        Self {
            refinement: 20,
            collocation_intervals: m.discretization.collocation_intervals,
            tolerance: 1e-5,
            integration_step_s: 0.01,
            integration_tolerance_m: 1.0,
        }
    }
}

/// Collects violations.
struct Acc {
    tol: f64,
    max: f64,
    list: Vec<Violation>,
}

impl Acc {
    /// Record `value` (SI) against the declared row.
    fn row(&mut self, name: impl FnOnce() -> String, value: f64, r: &Row) {
        let v = r.violation(value);
        self.max = self.max.max(v);
        if v > self.tol {
            self.list.push(Violation {
                name: name(),
                scaled: v,
                detail: format!("{value:.6} {} not in [{:.6}, {:.6}]", r.unit, r.lo, r.hi),
            });
        }
    }
}

/// The full state of a trajectory at `tau`.
pub fn state_at(t: &Trajectory, tau: f64, g: f64) -> VehicleAt<f64> {
    VehicleAt::from_flat(&t.spline.eval(tau), t.duration, tau, g)
}

/// Check `traj` (one per vehicle, in the mission's order) against the
/// mission's built-in terms.
pub fn check(mission: &Mission, traj: &[Trajectory], opt: &CheckOptions) -> CheckReport {
    check_terms(mission, &crate::builtin::mission_terms(mission), traj, opt)
}

/// Check `traj` against every term of `terms`: path terms on the fine grid
/// `i / (refinement N_c)`, initial and terminal terms at tau = 0 and 1,
/// pairwise terms on a fine common-time grid, duration terms; the objective
/// recomputed from the cost terms (running costs by the trapezoid rule on
/// the collocation grid); the forward integration of eqs (14)-(15).
pub fn check_terms(
    mission: &Mission,
    terms: &TermSet,
    traj: &[Trajectory],
    opt: &CheckOptions,
) -> CheckReport {
    // the forward integration (a third of the check's work, or more) needs
    // nothing of the rest: a second thread integrates the vehicles one after
    // the other beside it, and this one takes the vehicles left once its
    // own part is done
    let p1 = Problem1::new(mission.clone());
    let next = std::sync::atomic::AtomicUsize::new(0);
    let integrate = || {
        let mut out = Vec::new();
        loop {
            let j = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let Some(t) = traj.get(j) else {
                return out;
            };
            out.push((
                j,
                integration_deviation(&p1, t, mission.g, opt.integration_step_s),
            ));
        }
    };
    let (mut rep, devs) = std::thread::scope(|scope| {
        let worker = std::thread::Builder::new().spawn_scoped(scope, integrate);
        let rep = check_sampled(mission, terms, traj, opt);
        let mut devs = integrate();
        if let Ok(h) = worker {
            devs.extend(h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)));
        }
        devs.sort_by_key(|d| d.0);
        (rep, devs.into_iter().map(|d| d.1))
    });
    for (v, d) in rep.vehicles.iter_mut().zip(devs) {
        v.integration_deviation_m = d;
    }
    rep.max_integration_deviation_m = rep
        .vehicles
        .iter()
        .map(|v| v.integration_deviation_m)
        .fold(0.0, f64::max);
    rep
}

/// [`check_terms`] without the forward integration (deviations 0).
fn check_sampled(
    mission: &Mission,
    terms: &TermSet,
    traj: &[Trajectory],
    opt: &CheckOptions,
) -> CheckReport {
    let n_c = opt.collocation_intervals.max(1);
    let fine = opt.refinement.max(1) * n_c;
    let mut acc = Acc {
        tol: opt.tolerance,
        max: 0.0,
        list: Vec::new(),
    };
    let mut vals = Vec::new();
    let mut objective_terms = Vec::new();
    let radars = mission.radar_models();
    let vehicles: Vec<VehicleFigures> = (mission.vehicles.iter().zip(traj).enumerate())
        .map(|(j, (v, t))| {
            let vehicle = (j, v, t);
            check_vehicle(
                mission,
                terms,
                vehicle,
                opt,
                &radars,
                &mut acc,
                &mut objective_terms,
            )
        })
        .collect();
    // mission-wide duration terms
    for term in &terms.durations {
        for (bi, (vs, rows)) in term.blocks().iter().enumerate() {
            term.values(bi, [traj[vs[0]].duration, traj[vs[1]].duration], &mut vals);
            for (r, &x) in rows.iter().zip(&vals) {
                acc.row(|| r.name.clone(), x, r);
            }
        }
    }
    check_pairs(mission, terms, traj, fine, &mut acc);
    let closest = closest_approach(mission, terms, traj, fine);
    let names: Vec<String> = mission.vehicles.iter().map(|v| v.name.clone()).collect();
    let objective = objective_terms.iter().map(|c| c.value).sum();
    acc.list
        .sort_by(|a, b| b.scaled.total_cmp(&a.scaled).then(a.name.cmp(&b.name)));
    CheckReport {
        refinement: opt.refinement,
        collocation_intervals: n_c,
        objective,
        vehicles,
        min_separation_m: closest.as_ref().map_or(f64::INFINITY, |c| c.1),
        min_separation_pair: closest.as_ref().map(|c| c.0.clone()),
        min_separation_t_s: closest.map(|c| c.2),
        max_violation: acc.max,
        max_integration_deviation_m: 0.0,
        objective_terms,
        terms: terms.names(),
        certificates: certify_terms(terms, traj, &names, opt.tolerance),
        violations: acc.list,
        tolerance: opt.tolerance,
        integration_tolerance_m: opt.integration_tolerance_m,
    }
}

/// Vehicle `j`'s rows on the fine grid (with the continuous minima of its
/// path rows between the samples), its one-place rows, its cost terms
/// (into `objective_terms`) and its figures of MODEL.md.
fn check_vehicle(
    mission: &Mission,
    terms: &TermSet,
    (j, v, t): (usize, &Vehicle, &Trajectory),
    opt: &CheckOptions,
    radars: &[Radar],
    acc: &mut Acc,
    objective_terms: &mut Vec<CostPart>,
) -> VehicleFigures {
    let g = mission.g;
    let n_c = opt.collocation_intervals.max(1);
    let fine = opt.refinement.max(1) * n_c;
    let mut vals = Vec::new();
    let nm = &v.name;
    if !(t.duration.is_finite() && t.duration > 0.0) {
        let r = Row::at_least("T", 1e-9).scale(TIME).unit("s");
        acc.row(|| format!("{nm}.T"), t.duration, &r);
    }
    // path terms on the fine grid, then the one-place terms and costs
    let fine_states: Vec<VehicleAt<f64>> = (0..=fine)
        .map(|i| state_at(t, i as f64 / fine as f64, g))
        .collect();
    for term in terms.vehicle.iter().filter(|x| x.applies(j)) {
        let rows = term.rows(j);
        let mut one = |s: &VehicleAt<f64>, acc: &mut Acc| {
            term.values(j, s, &mut vals);
            for (r, &x) in rows.iter().zip(&vals) {
                acc.row(|| row_name(nm, &r.name, None), x, r);
            }
        };
        match term.kind() {
            Kind::Path => {
                let table = path_values(&**term, j, &fine_states);
                for (s, vals) in fine_states.iter().zip(table.samples()) {
                    for (r, &x) in rows.iter().zip(vals) {
                        let name = || row_name(nm, &r.name, Some(&place_tag(s.tau, n_c)));
                        acc.row(name, x, r);
                    }
                }
                // the continuous minima between the samples
                let xs: Vec<f64> = fine_states.iter().map(|s| s.tau).collect();
                for (ri, d) in path_dips(&**term, j, t, &xs, &table, g) {
                    if d.margin < 0.0 {
                        let s = state_at(t, d.at, g);
                        term.values(j, &s, &mut vals);
                        let r = &rows[ri];
                        acc.row(
                            || row_name(nm, &r.name, Some(&place_tag(d.at, n_c))),
                            vals[ri],
                            r,
                        );
                    }
                }
            }
            Kind::Initial => one(&fine_states[0], acc),
            Kind::Terminal => one(&fine_states[fine], acc),
            Kind::RunningCost | Kind::TerminalCost | Kind::DurationCost => {
                let value = if term.kind() == Kind::RunningCost {
                    (0..=n_c)
                        .map(|n| {
                            let w = if n == 0 || n == n_c { 0.5 } else { 1.0 } / n_c as f64;
                            term.values(j, &fine_states[n * opt.refinement.max(1)], &mut vals);
                            w * vals[0]
                        })
                        .sum()
                } else {
                    term.values(j, &fine_states[fine], &mut vals);
                    vals[0]
                };
                objective_terms.push(CostPart {
                    term: term.name().to_string(),
                    vehicle: nm.clone(),
                    value,
                });
            }
        }
    }
    // figures of MODEL.md
    let mut jprd = 0.0;
    for n in 0..=n_c {
        let w = if n == 0 || n == n_c { 0.5 } else { 1.0 } / n_c as f64;
        jprd += w * prd(&t.spline.position(n as f64 / n_c as f64), radars);
    }
    let s1 = &fine_states[fine];
    let rel = [s1.pos[0], s1.pos[1], s1.pos[2], s1.v, s1.gamma, s1.psi];
    let damage = damage_probability(rel, &mission.weapon_for(j), g);
    VehicleFigures {
        name: nm.clone(),
        arrival_s: t.duration,
        gamma_s: v.gamma_s,
        mean_detection: jprd,
        damage,
        integration_deviation_m: 0.0,
    }
}

/// The pairwise terms on each pair's fine common-time grid and their
/// continuous minima between its samples.
fn check_pairs(
    mission: &Mission,
    terms: &TermSet,
    traj: &[Trajectory],
    fine: usize,
    acc: &mut Acc,
) {
    let mut vals = Vec::new();
    for term in &terms.pair {
        for j in 0..traj.len() {
            for k in j + 1..traj.len() {
                if !term.applies(j, k) {
                    continue;
                }
                let rows = term.rows(j, k);
                let pair = pair_label(
                    term.name(),
                    &mission.vehicles[j].name,
                    &mission.vehicles[k].name,
                );
                let grid: Vec<_> = common_times(traj, j, k, fine).collect();
                let mut record =
                    |time: f64, a: &VehicleAt<f64>, b: &VehicleAt<f64>, acc: &mut Acc| {
                        term.values(j, k, a, b, &mut vals);
                        for (r, &x) in rows.iter().zip(&vals) {
                            let name = || {
                                pair_row_name(&pair, term.name(), &r.name, &format!("t={time:.2}s"))
                            };
                            acc.row(name, x, r);
                        }
                    };
                let table = pair_values(&**term, j, k, &grid);
                let xs: Vec<f64> = grid.iter().map(|x| x.0).collect();
                for (&time, vals) in xs.iter().zip(table.samples()) {
                    for (r, &x) in rows.iter().zip(vals) {
                        let name =
                            || pair_row_name(&pair, term.name(), &r.name, &format!("t={time:.2}s"));
                        acc.row(name, x, r);
                    }
                }
                for (_, d) in pair_dips(&**term, (j, k), traj, &xs, &table) {
                    if d.margin < 0.0 {
                        let (a, b) = pair_states(traj, j, k, d.at);
                        record(d.at, &a, &b, acc);
                    }
                }
            }
        }
    }
}

/// The fine common-time grid of a pair: `(t, state of j, state of k)` at
/// `t_i = i min(T_j, T_k) / fine` (positions and t).
fn common_times(
    traj: &[Trajectory],
    j: usize,
    k: usize,
    fine: usize,
) -> impl Iterator<Item = (f64, VehicleAt<f64>, VehicleAt<f64>)> + '_ {
    let tmin = traj[j].duration.min(traj[k].duration);
    (0..=fine).map(move |i| {
        let time = tmin * i as f64 / fine as f64;
        let (a, b) = pair_states(traj, j, k, time);
        (time, a, b)
    })
}

/// The points of `j` and `k` at the common true time `time`: what a
/// pairwise term reads ([`DynPairTerm::values`]: the position, the
/// duration, tau and t); the other fields are NaN.
fn pair_states(
    traj: &[Trajectory],
    j: usize,
    k: usize,
    time: f64,
) -> (VehicleAt<f64>, VehicleAt<f64>) {
    let at = |t: &Trajectory| {
        let tau = (time / t.duration).clamp(0.0, 1.0);
        let mut s = VehicleAt::nan(tau);
        s.pos = t.spline.position(tau);
        s.duration = t.duration;
        s.t = time;
        s
    };
    (at(&traj[j]), at(&traj[k]))
}

/// A term's row values at the samples of a grid, `n` per sample in one
/// buffer.
struct Table {
    n: usize,
    v: Vec<f64>,
}

impl Table {
    /// Fill from `eval(sample, out)` for each of `len` samples.
    fn new(len: usize, mut eval: impl FnMut(usize, &mut Vec<f64>)) -> Self {
        let (mut buf, mut v, mut n) = (Vec::new(), Vec::new(), 0);
        for i in 0..len {
            eval(i, &mut buf);
            n = buf.len();
            v.extend_from_slice(&buf);
        }
        Table { n, v }
    }
    /// The row values of every sample.
    fn samples(&self) -> impl Iterator<Item = &[f64]> {
        let n = self.n;
        (0..self.v.len().checked_div(n).unwrap_or(0)).map(move |i| &self.v[i * n..(i + 1) * n])
    }
}

/// The row values of path term `term` of vehicle `j` at the samples
/// `states`.
fn path_values(term: &dyn DynVehicleTerm, j: usize, states: &[VehicleAt<f64>]) -> Table {
    Table::new(states.len(), |i, out| term.values(j, &states[i], out))
}

/// The row values of pairwise term `term` of the pair `(j, k)` on its
/// common-time grid `grid`.
fn pair_values(
    term: &dyn DynPairTerm,
    j: usize,
    k: usize,
    grid: &[(f64, VehicleAt<f64>, VehicleAt<f64>)],
) -> Table {
    Table::new(grid.len(), |i, out| {
        term.values(j, k, &grid[i].1, &grid[i].2, out)
    })
}

/// The largest violation of `rows` per sample of `table`.
fn worst_per_sample(rows: &[Row], table: &Table) -> Vec<f64> {
    table
        .samples()
        .map(|vals| {
            rows.iter()
                .zip(vals)
                .map(|(r, &x)| r.violation(x))
                .fold(0.0, f64::max)
        })
        .collect()
}

/// The sampled margins of row `ri` (declared as `r`) in `table`.
fn margins(r: &Row, ri: usize, table: &Table) -> Vec<f64> {
    table
        .samples()
        .map(|v| margin(r.lo, r.hi, r.scale, v[ri]))
        .collect()
}

/// The continuous minima `(row, dip)` of every row of path term `term` of
/// vehicle `j` that could fall below zero between the samples at the
/// increasing `xs` (tau) with row values `table` ([`path_values`]).
fn path_dips(
    term: &dyn DynVehicleTerm,
    j: usize,
    t: &Trajectory,
    xs: &[f64],
    table: &Table,
    g: f64,
) -> Vec<(usize, Dip)> {
    let rows = term.rows(j);
    let mut vals = Vec::new();
    let mut out = Vec::new();
    for (ri, r) in rows.iter().enumerate() {
        let ms = margins(r, ri, table);
        let f = |tau: f64| {
            term.values(j, &state_at(t, tau, g), &mut vals);
            margin(r.lo, r.hi, r.scale, vals[ri])
        };
        out.extend(dips(xs, &ms, 0.0, f).into_iter().map(|d| (ri, d)));
    }
    out
}

/// The continuous minima `(row, dip)` of every row of pairwise term
/// `term` of the pair `(j, k)` that could fall below zero between the
/// samples of the common time `xs` with row values `table`
/// ([`pair_values`]; `dip.at` is the time, s).
fn pair_dips(
    term: &dyn DynPairTerm,
    (j, k): (usize, usize),
    traj: &[Trajectory],
    xs: &[f64],
    table: &Table,
) -> Vec<(usize, Dip)> {
    let rows = term.rows(j, k);
    let mut vals = Vec::new();
    let mut out = Vec::new();
    for (ri, r) in rows.iter().enumerate() {
        let ms = margins(r, ri, table);
        let f = |time: f64| {
            let (a, b) = pair_states(traj, j, k, time);
            term.values(j, k, &a, &b, &mut vals);
            margin(r.lo, r.hi, r.scale, vals[ri])
        };
        out.extend(dips(xs, &ms, 0.0, f).into_iter().map(|d| (ri, d)));
    }
    out
}

/// The closest approach of two aircraft over the pairs of the
/// `separation` term: `(pair, distance m, common time s)`, the continuous
/// minimum of the distance between the fine common-time samples around
/// every sampled local minimum that could undercut the smallest sample.
fn closest_approach(
    mission: &Mission,
    terms: &TermSet,
    traj: &[Trajectory],
    fine: usize,
) -> Option<([String; 2], f64, f64)> {
    let term = terms.pair.iter().find(|t| t.name() == "separation")?;
    let pairs: Vec<(usize, usize)> = (0..traj.len())
        .flat_map(|j| (j + 1..traj.len()).map(move |k| (j, k)))
        .filter(|&(j, k)| term.applies(j, k))
        .collect();
    let series: Vec<(Vec<f64>, Vec<f64>)> = pairs
        .iter()
        .map(|&(j, k)| {
            common_times(traj, j, k, fine)
                .map(|(time, a, b)| (time, dist3(&a.pos, &b.pos)))
                .unzip()
        })
        .collect();
    let floor = series
        .iter()
        .flat_map(|(_, d)| d.iter().copied())
        .fold(f64::INFINITY, f64::min);
    let mut best: Option<([String; 2], f64, f64)> = None;
    for (&(j, k), (xs, ds)) in pairs.iter().zip(&series) {
        let f = |time: f64| {
            let (a, b) = pair_states(traj, j, k, time);
            let d = dist3(&a.pos, &b.pos);
            if d.is_nan() {
                f64::NEG_INFINITY
            } else {
                d
            }
        };
        for d in dips(xs, ds, floor + 1e-9 * floor.abs().max(1.0), f) {
            // NaN positions count as the closest approach
            let dist = if d.margin.is_nan() {
                f64::NEG_INFINITY
            } else {
                d.margin
            };
            if best.as_ref().is_none_or(|b| dist < b.1) {
                let names = [
                    mission.vehicles[j].name.clone(),
                    mission.vehicles[k].name.clone(),
                ];
                best = Some((names, dist, d.at));
            }
        }
    }
    best
}

/// Largest position deviation (m) of an RK4 integration of eqs (14)-(15)
/// in true time, with the controls recovered from the flat outputs, from
/// the spline.
fn integration_deviation(p1: &Problem1, t: &Trajectory, g: f64, step: f64) -> f64 {
    let s0 = t.state(0.0, g);
    let mut x: State = [s0.pos[0], s0.pos[1], s0.pos[2], s0.v, s0.gamma, s0.psi];
    // RK4 reads the controls twice at the midpoint of a step (and at its
    // end, the next step's start, when the times agree to the bit): the
    // controls of the last two times are kept
    let seen = std::cell::Cell::new([(f64::NAN, None::<Controls>); 2]);
    let ctrl = |time: f64| {
        let mut memo = seen.get();
        if let Some(c) = memo.iter().find(|m| m.0.to_bits() == time.to_bits()) {
            if let Some(c) = c.1 {
                return c;
            }
        }
        let tau = (time / t.duration).min(1.0);
        let s = crate::flatness::flat_controls(&t.spline.eval(tau), t.duration, g);
        let c = Controls {
            a: s.a,
            n_x: s.n_x,
            b: s.b,
        };
        memo = [memo[1], (time, Some(c))];
        seen.set(memo);
        c
    };
    let f = |time: f64, x: &State| p1.dynamics(x, &ctrl(time));
    let steps = (t.duration / step).ceil().max(1.0);
    if !(t.duration.is_finite() && steps < 1e8) {
        return f64::INFINITY;
    }
    let steps = steps as usize;
    let dt = t.duration / steps as f64;
    let mut dev: f64 = 0.0;
    for k in 0..steps {
        x = rk4_step(&x, k as f64 * dt, dt, &f);
        let p = t.spline.position((k + 1) as f64 / steps as f64);
        let d = dist3(&[x[0], x[1], x[2]], &p);
        dev = if d.is_nan() {
            f64::INFINITY
        } else {
            dev.max(d)
        };
    }
    dev
}

/// The runs of consecutive grid points whose worst violation exceeds
/// `tol`: `(last unviolated point before, worst point, first unviolated
/// point after)` as indices into `worst` (clamped to the grid).
fn violated_runs(worst: &[f64], tol: f64) -> Vec<(usize, usize, usize)> {
    let mut out = Vec::new();
    // (first index, worst index, its value) of the current run
    let mut run: Option<(usize, usize, f64)> = None;
    for (i, &w) in worst.iter().enumerate() {
        if w > tol {
            match &mut run {
                None => run = Some((i, i, w)),
                Some((_, bi, bw)) if w > *bw => {
                    *bi = i;
                    *bw = w;
                }
                _ => {}
            }
        } else if let Some((first, bi, _)) = run.take() {
            out.push((first.saturating_sub(1), bi, i));
        }
    }
    if let Some((first, bi, _)) = run {
        out.push((first.saturating_sub(1), bi, worst.len() - 1));
    }
    out
}

/// Where refinement rows go for one term on one grid (abscissae `xs`,
/// worst violation per sample `worst`, the term's continuous minima
/// `dips`): at the argmin of every continuous minimum violated by more
/// than `dip_tol`, and in every run of samples violated by more than `tol` of violated samples also at the midpoints
/// between its worst sample and the unviolated samples on either side (one
/// round quarters the gap instead of halving it: the bulge of a cubic
/// between rows shrinks about 16 times per halving); a run without a
/// continuous minimum gets its worst sample. Sorted, without repeats.
fn refinement_places(
    xs: &[f64],
    worst: &[f64],
    dips: &[(usize, Dip)],
    tol: f64,
    dip_tol: f64,
) -> Vec<f64> {
    let violated: Vec<f64> = dips
        .iter()
        .filter(|(_, d)| -d.margin > dip_tol)
        .map(|(_, d)| d.at)
        .collect();
    let mut out = violated.clone();
    for (lo, bi, end) in violated_runs(worst, tol) {
        let (a, b) = ((lo + bi) / 2, (bi + end) / 2);
        if a != bi && a != lo {
            out.push(xs[a]);
        }
        if b != bi && b != end {
            out.push(xs[b]);
        }
        if !violated.iter().any(|&x| x >= xs[lo] && x <= xs[end]) {
            out.push(xs[bi]);
        }
    }
    out.sort_by(f64::total_cmp);
    out.dedup_by(|a, b| (*a - *b).abs() <= 1e-12);
    out
}

/// For refinement: per vehicle, the rows `(tau, path term index, row
/// index)` to add: for each row of each path term, the argmins of its
/// continuous minima violated by more than `dip_tol` (scaled units)
/// between the samples `i / fine`, and the worst and quarter points of
/// every run of samples where it is violated by more than `tol`
/// ([`refinement_places`]). Only the violated row goes in at a place (a
/// speed bound, not the whole flight envelope): the term's other rows hold
/// there. With `dip_tol` the check's tolerance, a dip the check accepts
/// adds no row (a row there moves the next dips and costs rounds).
pub fn refinement_points(
    mission: &Mission,
    terms: &TermSet,
    traj: &[Trajectory],
    fine: usize,
    tol: f64,
    dip_tol: f64,
) -> Vec<Vec<(f64, usize, usize)>> {
    traj.iter()
        .enumerate()
        .map(|(j, t)| {
            let states: Vec<VehicleAt<f64>> = (0..=fine)
                .map(|i| state_at(t, i as f64 / fine as f64, mission.g))
                .collect();
            let xs: Vec<f64> = states.iter().map(|s| s.tau).collect();
            let mut out = Vec::new();
            for (ti, term) in terms.vehicle.iter().enumerate() {
                if term.kind() != Kind::Path || !term.applies(j) {
                    continue;
                }
                let table = path_values(&**term, j, &states);
                let rows = term.rows(j);
                let d = path_dips(&**term, j, t, &xs, &table, mission.g);
                for (ri, r) in rows.iter().enumerate() {
                    let worst: Vec<f64> = table.samples().map(|v| r.violation(v[ri])).collect();
                    let dr: Vec<(usize, Dip)> = d.iter().filter(|x| x.0 == ri).cloned().collect();
                    out.extend(
                        refinement_places(&xs, &worst, &dr, tol, dip_tol)
                            .into_iter()
                            .map(|tau| (tau, ti, ri)),
                    );
                }
            }
            out.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
            out
        })
        .collect()
}

/// For refinement of pairwise terms: on the fine common-time grid of every
/// pair, the argmins of the continuous minima violated by more than
/// `dip_tol` and the quarter points of every run violated by more than
/// `tol` ([`refinement_places`]),
/// as [`PairPoint`]s at `frac = t / T_early` (the earlier vehicle by the
/// timing's order).
pub fn pair_refinement_points(
    mission: &Mission,
    terms: &TermSet,
    traj: &[Trajectory],
    fine: usize,
    tol: f64,
    dip_tol: f64,
) -> Vec<PairPoint> {
    let ranks = mission.timing.ranks(mission.vehicles.len());
    let mut out = Vec::new();
    for (ti, term) in terms.pair.iter().enumerate() {
        for j in 0..traj.len() {
            for k in j + 1..traj.len() {
                if !term.applies(j, k) {
                    continue;
                }
                let rows = term.rows(j, k);
                let grid: Vec<(f64, VehicleAt<f64>, VehicleAt<f64>)> =
                    common_times(traj, j, k, fine).collect();
                let table = pair_values(&**term, j, k, &grid);
                let worst = worst_per_sample(&rows, &table);
                let t_early = if ranks[k] < ranks[j] {
                    traj[k].duration
                } else {
                    traj[j].duration
                };
                let xs: Vec<f64> = grid.iter().map(|x| x.0).collect();
                let d = pair_dips(&**term, (j, k), traj, &xs, &table);
                for time in refinement_places(&xs, &worst, &d, tol, dip_tol) {
                    out.push(PairPoint {
                        term: ti,
                        j,
                        k,
                        frac: (time / t_early).clamp(0.0, 1.0),
                    });
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::{refinement_places, Dip};

    #[test]
    fn each_violated_run_gives_its_argmin_or_worst_point_and_the_quarter_points() {
        let tol = 1e-6;
        let xs: Vec<f64> = (0..16).map(f64::from).collect();
        // run 3..=9 worst at 6 (unviolated 2 and 10): 4, 6, 8
        let mut w = vec![0.0; 16];
        for (i, v) in [
            (3, 1e-3),
            (4, 2e-3),
            (5, 4e-3),
            (6, 5e-3),
            (7, 3e-3),
            (8, 1e-3),
            (9, 1e-4),
        ] {
            w[i] = v;
        }
        // a run of one point: itself only
        w[13] = 1e-2;
        assert_eq!(
            refinement_places(&xs, &w, &[], tol, tol),
            vec![4.0, 6.0, 8.0, 13.0]
        );
        // a continuous minimum inside a run replaces its worst sample; one
        // between unviolated samples is a point of its own; one within
        // tolerance is none
        let dip = |at, margin| (0, Dip { at, margin });
        let d = [dip(5.7, -6e-3), dip(11.4, -1e-4), dip(0.5, -1e-7)];
        assert_eq!(
            refinement_places(&xs, &w, &d, tol, tol),
            vec![4.0, 5.7, 8.0, 11.4, 13.0]
        );
        // a run reaching the end of the grid
        let mut e = vec![0.0; 8];
        e[5] = 1e-3;
        e[6] = 2e-3;
        e[7] = 3e-3;
        assert_eq!(
            refinement_places(&xs[..8], &e, &[], tol, tol),
            vec![5.0, 7.0]
        );
        assert!(refinement_places(&xs[..3], &[0.0, 1e-7, 0.0], &[], tol, tol).is_empty());
    }
}
