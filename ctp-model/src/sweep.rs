//! An independent sweep of a solution's continuous rows: the worst margin
//! of every row of every path and pairwise term over the whole trajectory,
//! found without the check's code ([`crate::verify`], [`crate::minima`],
//! [`crate::certify`]), so that the check itself can be tested.
//!
//! The sweep shares only the term declarations ([`crate::declare`]: what a
//! row *is*) and the flatness map with the check. Everything that decides
//! *where* a row is judged is its own:
//!
//! * a dense grid of [`SAMPLES_PER_INTERVAL`] samples per collocation
//!   interval (ten times the check's 20x grid) in tau for path terms, and
//!   in the common true time `t in [0, min(T_j, T_k)]` for pairwise terms
//!   (MODEL.md, eq 7);
//! * around the lowest local minima of each sampled row, a nested grid
//!   search (J. Kiefer's sequential search for a minimum, *Proc. Amer.
//!   Math. Soc.* 4, 1953, in its simplest uniform form): the bracket
//!   between the neighbours of the best of nine evenly spaced points is
//!   searched again, until it is narrower than 1e-12 of the abscissa's
//!   range. No parabola and no assumption that the margin is unimodal in
//!   the bracket, unlike the Brent search of [`crate::minima`].
//!
//! The report gives per term and row the worst margin over every vehicle
//! (or pair), where it is, and whether the check claims a certificate for
//! the row ([`crate::certify::certify_terms`]): a certified row with a
//! violation is a false certificate, a sampled row with a violation that
//! the check accepted is a missed minimum. Both are bugs of the check;
//! `docs/verification.md` has the table of the bundled and generated
//! cases.

use crate::certify::certify_terms;
use crate::declare::{DynPairTerm, DynVehicleTerm, Kind, Row, TermSet, VehicleAt};
use crate::mission::Mission;
use crate::problems::Trajectory;
use serde::{Deserialize, Serialize};

/// Dense samples per collocation interval (the check uses 20).
pub const SAMPLES_PER_INTERVAL: usize = 200;
/// Lowest local minima of the dense samples refined per row and vehicle
/// (or pair).
pub const MINIMA_PER_ROW: usize = 16;
/// Interior points of each round of the nested grid search.
const ZOOM_POINTS: usize = 8;
/// Rounds of the nested grid search at most (each narrows the bracket to
/// 2/9 of its width).
const ZOOM_ROUNDS: usize = 30;

/// Options of [`sweep`].
#[derive(Clone, Debug, PartialEq)]
pub struct SweepOptions {
    /// Dense samples per collocation interval.
    pub samples_per_interval: usize,
    /// Collocation intervals N_c of the solution.
    pub collocation_intervals: usize,
    /// Tolerance on rows, scaled units (the check's: 1e-5).
    pub tolerance: f64,
}

impl SweepOptions {
    /// [`SAMPLES_PER_INTERVAL`] on the mission's N_c, the check's tolerance.
    pub fn for_mission(m: &Mission) -> Self {
        Self {
            samples_per_interval: SAMPLES_PER_INTERVAL,
            collocation_intervals: m.discretization.collocation_intervals,
            tolerance: crate::verify::CheckOptions::for_mission(m).tolerance,
        }
    }
}

/// The worst of one row of one term over every vehicle (or pair).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RowSweep {
    /// Term name.
    pub term: String,
    /// Row name.
    pub row: String,
    /// `path` or `pair`.
    pub kind: String,
    /// Where the worst margin is: `UCAV2, tau=0.415031` or
    /// `UCAV1-UCAV3, t=123.456 s`.
    pub at: String,
    /// The smallest signed margin found, scaled (negative: violated).
    pub margin: f64,
    /// `max(0, -margin)`.
    pub violation: f64,
    /// The check claims a certificate for this row.
    pub certified: bool,
}

impl RowSweep {
    /// `term.row`, or the row alone when it is named after its term
    /// (`separation`, `nofly.NF1`, `area.x`).
    pub fn label(&self) -> String {
        if self.row == self.term || self.row.starts_with(&format!("{}.", self.term)) {
            self.row.clone()
        } else {
            format!("{}.{}", self.term, self.row)
        }
    }
}

/// What [`sweep`] found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepReport {
    /// Dense samples per collocation interval used.
    pub samples_per_interval: usize,
    /// Tolerance, scaled units.
    pub tolerance: f64,
    /// The largest violation of any row (scaled units, 0 when none).
    pub worst_violation: f64,
    /// The row of `worst_violation` (`envelope.n_x at UCAV2, tau=0.1435`),
    /// or of the smallest margin when nothing is violated; `None` when no
    /// row was swept.
    pub worst: Option<String>,
    /// The largest violation of a row the check certifies.
    pub certified_violation: f64,
    /// Rows swept that the check certifies / only samples.
    pub certified_rows: usize,
    /// See `certified_rows`.
    pub sampled_rows: usize,
    /// Row evaluations made (dense samples and grid-search points).
    pub evaluations: usize,
    /// Per term and row, in term order.
    pub rows: Vec<RowSweep>,
}

impl SweepReport {
    /// No row violated by more than the tolerance.
    pub fn holds(&self) -> bool {
        self.worst_violation <= self.tolerance
    }
}

/// The minimum of `f` on `[a, b]` by nested uniform grid search: the best
/// of `ZOOM_POINTS + 2` evenly spaced points (the ends included), then the
/// bracket between its neighbours, until narrower than `xtol`.
/// Deterministic. Returns `(x, f(x), evaluations)`.
pub fn zoom_min(mut f: impl FnMut(f64) -> f64, a: f64, b: f64, xtol: f64) -> (f64, f64, usize) {
    let (mut a, mut b) = (a.min(b), a.max(b));
    let mut best = (a, f64::INFINITY);
    let mut evals = 0;
    for _ in 0..ZOOM_ROUNDS {
        let h = (b - a) / (ZOOM_POINTS + 1) as f64;
        let x_at = |i: usize| {
            if i == ZOOM_POINTS + 1 {
                b
            } else {
                a + i as f64 * h
            }
        };
        // the best point of this round's grid (the first of equals)
        let mut round = (0, f64::INFINITY);
        for i in 0..=ZOOM_POINTS + 1 {
            let y = nan_low(f(x_at(i)));
            evals += 1;
            if y < round.1 || i == 0 {
                round = (i, y);
            }
        }
        let at = round.0;
        if round.1 < best.1 || best.1 == f64::INFINITY {
            best = (x_at(at), round.1);
        }
        (a, b) = (
            x_at(at.saturating_sub(1)),
            x_at((at + 1).min(ZOOM_POINTS + 1)),
        );
        if b - a <= xtol || round.1 == f64::NEG_INFINITY {
            break;
        }
    }
    (best.0, best.1, evals)
}

fn nan_low(y: f64) -> f64 {
    if y.is_nan() {
        f64::NEG_INFINITY
    } else {
        y
    }
}

/// Signed margin of `value` against `r`, scaled (negative: violated).
fn row_margin(r: &Row, value: f64) -> f64 {
    nan_low((value - r.lo).min(r.hi - value) / r.scale)
}

/// The lowest margin of a row sampled at `xs` as `ms`: every local
/// minimum of the samples (the lowest [`MINIMA_PER_ROW`]) refined by
/// [`zoom_min`] between its neighbours. `(x, margin, evaluations)`.
fn lowest(xs: &[f64], ms: &[f64], mut f: impl FnMut(f64) -> f64) -> (f64, f64, usize) {
    let n = ms.len();
    let mut minima: Vec<usize> = (0..n)
        .filter(|&i| (i == 0 || ms[i] < ms[i - 1]) && (i + 1 == n || ms[i] <= ms[i + 1]))
        .collect();
    minima.sort_by(|&p, &q| ms[p].total_cmp(&ms[q]).then(p.cmp(&q)));
    minima.truncate(MINIMA_PER_ROW);
    let range = (xs[n - 1] - xs[0]).abs().max(1e-300);
    let mut best = (xs[0], f64::INFINITY, 0);
    for i in minima {
        if ms[i] < best.1 {
            best = (xs[i], ms[i], best.2);
        }
        if !ms[i].is_finite() || n < 2 {
            continue;
        }
        let (a, b) = (xs[i.saturating_sub(1)], xs[(i + 1).min(n - 1)]);
        let (x, y, e) = zoom_min(&mut f, a, b, 1e-12 * range);
        best.2 += e;
        if y < best.1 {
            best = (x, y, best.2);
        }
    }
    best
}

/// The state of trajectory `t` at `tau` (the flatness map), its true time
/// `time`.
fn state(t: &Trajectory, tau: f64, time: f64, g: f64) -> VehicleAt<f64> {
    let mut s = VehicleAt::from_flat(&t.spline.eval(tau), t.duration, tau, g);
    s.t = time;
    s
}

/// Per-row sweep of one subject: `(row, at, margin)` and evaluations.
type Found = (Vec<(f64, f64)>, usize);

fn sweep_path(term: &dyn DynVehicleTerm, j: usize, t: &Trajectory, n: usize, g: f64) -> Found {
    let rows = term.rows(j);
    let mut vals = Vec::new();
    let xs: Vec<f64> = (0..=n).map(|i| i as f64 / n as f64).collect();
    let mut table = vec![Vec::with_capacity(xs.len()); rows.len()];
    for &tau in &xs {
        term.values(j, &state(t, tau, tau * t.duration, g), &mut vals);
        for (ri, r) in rows.iter().enumerate() {
            table[ri].push(row_margin(r, vals[ri]));
        }
    }
    let mut evals = xs.len() * rows.len();
    let mut out = Vec::new();
    for (ri, r) in rows.iter().enumerate() {
        let f = |tau: f64| {
            let mut v = Vec::new();
            term.values(j, &state(t, tau, tau * t.duration, g), &mut v);
            row_margin(r, v[ri])
        };
        let (x, m, e) = lowest(&xs, &table[ri], f);
        evals += e;
        out.push((x, m));
    }
    (out, evals)
}

fn sweep_pair(
    term: &dyn DynPairTerm,
    j: usize,
    k: usize,
    traj: &[Trajectory],
    n: usize,
    g: f64,
) -> Found {
    let rows = term.rows(j, k);
    let (tj, tk) = (&traj[j], &traj[k]);
    let tmin = tj.duration.min(tk.duration);
    let at = |time: f64, tr: &Trajectory| state(tr, (time / tr.duration).clamp(0.0, 1.0), time, g);
    let mut vals = Vec::new();
    let xs: Vec<f64> = (0..=n).map(|i| tmin * i as f64 / n as f64).collect();
    let mut table = vec![Vec::with_capacity(xs.len()); rows.len()];
    for &time in &xs {
        term.values(j, k, &at(time, tj), &at(time, tk), &mut vals);
        for (ri, r) in rows.iter().enumerate() {
            table[ri].push(row_margin(r, vals[ri]));
        }
    }
    let mut evals = xs.len() * rows.len();
    let mut out = Vec::new();
    for (ri, r) in rows.iter().enumerate() {
        let f = |time: f64| {
            let mut v = Vec::new();
            term.values(j, k, &at(time, tj), &at(time, tk), &mut v);
            row_margin(r, v[ri])
        };
        let (x, m, e) = lowest(&xs, &table[ri], f);
        evals += e;
        out.push((x, m));
    }
    (out, evals)
}

/// Keep the worse of `rows[i]` and a new finding.
fn worse(row: &mut RowSweep, margin: f64, at: impl FnOnce() -> String) {
    if margin < row.margin || row.at.is_empty() {
        row.margin = margin;
        row.violation = (-margin).max(0.0);
        row.at = at();
    }
}

/// Sweep every row of every path and pairwise term of `terms` on `traj`
/// (one per vehicle, in the mission's order): the worst margin of each row
/// over every vehicle or pair, on a dense grid refined by nested grid
/// search around its local minima.
pub fn sweep(
    mission: &Mission,
    terms: &TermSet,
    traj: &[Trajectory],
    opt: &SweepOptions,
) -> SweepReport {
    let g = mission.g;
    let n = opt.samples_per_interval.max(1) * opt.collocation_intervals.max(1);
    let names: Vec<String> = mission.vehicles.iter().map(|v| v.name.clone()).collect();
    let certs = certify_terms(terms, traj, &names, opt.tolerance);
    let certified = |term: &str, row: &str| {
        certs
            .iter()
            .any(|c| c.term == term && c.row == row && c.certified)
    };
    let new_row = |term: &str, r: &Row, kind: &str| RowSweep {
        term: term.to_string(),
        row: r.name.clone(),
        kind: kind.to_string(),
        at: String::new(),
        margin: f64::INFINITY,
        violation: 0.0,
        certified: certified(term, &r.name),
    };
    let mut rows: Vec<RowSweep> = Vec::new();
    let mut evaluations = 0;
    for term in terms.vehicle.iter().filter(|t| t.kind() == Kind::Path) {
        let first = rows.len();
        for (j, t) in traj.iter().enumerate().filter(|(j, _)| term.applies(*j)) {
            let declared = term.rows(j);
            if rows.len() == first {
                rows.extend(declared.iter().map(|r| new_row(term.name(), r, "path")));
            }
            let (found, e) = sweep_path(&**term, j, t, n, g);
            evaluations += e;
            for (ri, (x, m)) in found.into_iter().enumerate() {
                if let Some(row) = rows.get_mut(first + ri) {
                    worse(row, m, || format!("{}, tau={x:.6}", names[j]));
                }
            }
        }
    }
    for term in &terms.pair {
        let first = rows.len();
        for j in 0..traj.len() {
            for k in j + 1..traj.len() {
                if !term.applies(j, k) {
                    continue;
                }
                if rows.len() == first {
                    let declared = term.rows(j, k);
                    rows.extend(declared.iter().map(|r| new_row(term.name(), r, "pair")));
                }
                let (found, e) = sweep_pair(&**term, j, k, traj, n, g);
                evaluations += e;
                for (ri, (x, m)) in found.into_iter().enumerate() {
                    if let Some(row) = rows.get_mut(first + ri) {
                        worse(row, m, || format!("{}-{}, t={x:.3} s", names[j], names[k]));
                    }
                }
            }
        }
    }
    let worst_row = rows.iter().max_by(|a, b| {
        a.violation
            .total_cmp(&b.violation)
            .then(b.margin.total_cmp(&a.margin))
    });
    let worst_violation = rows.iter().map(|r| r.violation).fold(0.0, f64::max);
    SweepReport {
        samples_per_interval: opt.samples_per_interval,
        tolerance: opt.tolerance,
        worst_violation,
        worst: worst_row.map(|r| format!("{} at {}", r.label(), r.at)),
        certified_violation: rows
            .iter()
            .filter(|r| r.certified)
            .map(|r| r.violation)
            .fold(0.0, f64::max),
        certified_rows: rows.iter().filter(|r| r.certified).count(),
        sampled_rows: rows.iter().filter(|r| !r.certified).count(),
        evaluations,
        rows,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nested_grid_search_finds_interior_end_and_kinked_minima() {
        let (x, y, e) = zoom_min(|x| (x - 0.3).powi(2) - 1.0, 0.0, 1.0, 1e-12);
        assert!((x - 0.3).abs() < 1e-6 && (y + 1.0).abs() < 1e-12, "{x} {y}");
        assert!(e <= ZOOM_ROUNDS * (ZOOM_POINTS + 2));
        let (x, _, _) = zoom_min(|x| x, 2.0, 3.0, 1e-12);
        assert_eq!(x, 2.0);
        let (x, _, _) = zoom_min(|x| (x - 0.71).abs(), 0.5, 1.0, 1e-12);
        assert!((x - 0.71).abs() < 1e-10, "{x}");
        // three dips in one bracket: a local minimum, not a parabola's vertex
        let f = |x: f64| (20.0 * x).cos() + 0.1 * x;
        let (x, y, _) = zoom_min(f, 0.0, 1.0, 1e-12);
        assert!(y <= f(x - 1e-6) && y <= f(x + 1e-6) && y < -0.9, "{x} {y}");
        // NaN counts as the lowest
        let (_, y, _) = zoom_min(|x| if x > 0.5 { f64::NAN } else { 1.0 }, 0.0, 1.0, 1e-9);
        assert_eq!(y, f64::NEG_INFINITY);
    }

    #[test]
    fn the_lowest_minimum_between_samples_is_found() {
        let f = |x: f64| 4.0 * (x - 0.55).powi(2) - 0.01;
        let xs: Vec<f64> = (0..=10).map(|i| i as f64 / 10.0).collect();
        let ms: Vec<f64> = xs.iter().map(|&x| f(x)).collect();
        let (x, m, _) = lowest(&xs, &ms, f);
        assert!((x - 0.55).abs() < 1e-6, "{x}");
        assert!((m + 0.01).abs() < 1e-12, "{m}");
    }

    use crate::bspline::Spline;
    use proptest::prelude::*;

    /// A random spline of `m` control points in a 10 km box.
    fn spline(cps: &[(f64, f64, f64)]) -> Spline {
        Spline::new(cps.iter().map(|&(x, y, h)| [x, y, h]).collect())
    }

    fn points(m: usize) -> impl Strategy<Value = Vec<(f64, f64, f64)>> {
        prop::collection::vec((0.0..10_000.0, 0.0..10_000.0, 1_000.0..3_000.0), m)
    }

    /// The lowest margin the check's search ([`crate::minima::dips`] at
    /// threshold 0, and the samples) finds on `n` samples of `[0, x1]`,
    /// and the sweep's on ten times as many.
    fn both(f: impl Fn(f64) -> f64, x1: f64, n: usize) -> (f64, f64) {
        let xs: Vec<f64> = (0..=n).map(|i| x1 * i as f64 / n as f64).collect();
        let ms: Vec<f64> = xs.iter().map(|&x| f(x)).collect();
        let found = crate::minima::dips(&xs, &ms, 0.0, &f)
            .iter()
            .map(|d| d.margin)
            .chain(ms.iter().copied())
            .fold(f64::INFINITY, f64::min);
        let dense: Vec<f64> = (0..=10 * n)
            .map(|i| x1 * i as f64 / (10 * n) as f64)
            .collect();
        let dm: Vec<f64> = dense.iter().map(|&x| f(x)).collect();
        (found, lowest(&dense, &dm, &f).1)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// The separation of two random aircraft with different durations,
        /// d_safe placed within 50 m of their closest approach (near-tangent
        /// minima between the samples): wherever the dense sweep finds a
        /// violation, the check's minima find it to within 1e-5 scaled.
        #[test]
        fn continuous_minima_of_separation_are_never_above_the_dense_minimum(
            a in points(8), b in points(8),
            ta in 100.0..200.0f64, tb in 100.0..200.0f64,
            shift in 0.0..0.05f64,
        ) {
            let (sa, sb) = (spline(&a), spline(&b));
            let dist = |t: f64| {
                let (p, q) = (sa.eval((t / ta).min(1.0)).p, sb.eval((t / tb).min(1.0)).p);
                ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt() / 1000.0
            };
            let t1 = ta.min(tb);
            let (_, closest) = both(dist, t1, 100);
            let f = |t: f64| dist(t) - (closest + shift);
            let (found, dense) = both(f, t1, 100);
            if dense < 0.0 {
                prop_assert!(found <= dense + 1e-5, "check {found} vs sweep {dense}");
            }
        }

        /// The altitude of a random spline under a ceiling placed within
        /// 50 m of its highest point (a path row), on 100 samples.
        #[test]
        fn continuous_minima_of_a_path_row_are_never_above_the_dense_minimum(
            a in points(10), shift in 0.0..0.05f64,
        ) {
            let sa = spline(&a);
            let h = |tau: f64| -sa.eval(tau).p[2] / 1000.0;
            let (_, top) = both(h, 1.0, 100);
            let f = |tau: f64| h(tau) - (top + shift);
            let (found, dense) = both(f, 1.0, 100);
            if dense < 0.0 {
                prop_assert!(found <= dense + 1e-5, "check {found} vs sweep {dense}");
            }
        }
    }
}
