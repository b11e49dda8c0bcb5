//! Certificates for terms of the position alone, from the convex-hull
//! property of Bézier curves.
//!
//! On each knot span a cubic B-spline is a cubic polynomial, the Bézier
//! curve of the four points `p(a)`, `p(a) + h p'(a) / 3`, `p(b) - h p'(b) /
//! 3`, `p(b)` (`h = b - a`), and a Bézier curve lies in the convex hull of
//! its control points (G. Farin, *Curves and Surfaces for CAGD*, 5th ed.,
//! ch. 4). A row whose value over that hull is within its bounds holds on
//! the whole span, between every pair of samples. Where it does not close,
//! the segment is split at its middle by de Casteljau's algorithm, whose
//! control polygons converge to the curve quadratically, until it closes,
//! or the subdivision budget is spent (then the row stays sampled, judged
//! by the fine grid and its continuous minima alone).
//!
//! Separation of two aircraft is certified on the difference of their
//! splines when they share a knot vector and their durations are equal (up
//! to a slack that bounds the shift in time: the largest speed in tau,
//! from the hull of the derivative's control points, times the relative
//! duration difference).

use crate::bspline::Spline;
use crate::declare::{Kind, Row, TermSet};
use crate::trajectory::Trajectory;
use serde::{Deserialize, Serialize};

/// Segments of subdivision one row of one vehicle (or pair) may use.
pub const BUDGET: usize = 4096;
/// Deepest subdivision of a knot span (a span split 2^24 times).
pub const MAX_DEPTH: usize = 24;
/// Largest shift (m) between the later aircraft's position at tau and at
/// the common time that still counts as equal durations: the certificate
/// of separation widens its hull by it.
pub const SLACK_M: f64 = 1e-3;

/// How one row of a path or pairwise term was judged between the samples.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Certificate {
    /// Term name.
    pub term: String,
    /// Row name.
    pub row: String,
    /// Certified for every vehicle (or pair) it applies to: the row holds
    /// on the whole trajectory to the check's tolerance, not only at the
    /// samples.
    pub certified: bool,
    /// How: `convex hull, N segments`, or why it is only sampled (`the
    /// row reads more than the position`).
    pub detail: String,
}

/// Certify every row of every path and pairwise term of `terms` on the
/// trajectories that it can be: a row of the position alone (area,
/// altitude, threats, no-fly zones, position-only user terms that bound
/// themselves) and separation of aircraft with the same knots and equal
/// durations. `tol` is the check's tolerance (scaled units): a
/// certificate shows the row violated by at most that much anywhere.
/// `names` are the vehicles' names, for the details.
pub fn certify_terms(
    terms: &TermSet,
    traj: &[Trajectory],
    names: &[String],
    tol: f64,
) -> Vec<Certificate> {
    let spans_of: Vec<Vec<Bezier>> = traj.iter().map(|t| spans(&t.spline)).collect();
    let mut out = Vec::new();
    for term in terms.vehicle.iter().filter(|t| t.kind() == Kind::Path) {
        let Some(j0) = (0..traj.len()).find(|&j| term.applies(j)) else {
            continue;
        };
        for (ri, r) in term.rows(j0).iter().enumerate() {
            let mut segments = 0;
            let mut failed: Option<String> = None;
            for (j, spans) in spans_of
                .iter()
                .enumerate()
                .filter(|(j, _)| term.applies(*j))
            {
                let row = &term.rows(j)[ri];
                let mut ok = |b: &Bezier| {
                    within(term.hull_bounds(j, b).get(ri).copied().flatten(), row, tol)
                };
                match close_all(spans, &mut ok) {
                    Some(n) => segments += n,
                    None => {
                        failed = Some(
                            if term
                                .hull_bounds(j, &spans[0])
                                .get(ri)
                                .copied()
                                .flatten()
                                .is_none()
                            {
                                "the row reads more than the position".into()
                            } else {
                                format!("the hull did not close for {}", names[j])
                            },
                        );
                        break;
                    }
                }
            }
            out.push(certificate(term.name(), &r.name, segments, failed));
        }
    }
    for term in &terms.pair {
        let pairs: Vec<(usize, usize)> = (0..traj.len())
            .flat_map(|j| (j + 1..traj.len()).map(move |k| (j, k)))
            .filter(|&(j, k)| term.applies(j, k))
            .collect();
        let Some(&(j0, k0)) = pairs.first() else {
            continue;
        };
        for (ri, r) in term.rows(j0, k0).iter().enumerate() {
            let mut segments = 0;
            let mut failed: Option<String> = None;
            for &(j, k) in &pairs {
                let row = &term.rows(j, k)[ri];
                match certify_pair(&**term, ri, row, &traj[j], &traj[k], tol) {
                    Ok(n) => segments += n,
                    Err(why) => {
                        failed = Some(format!("{why} ({}, {})", names[j], names[k]));
                        break;
                    }
                }
            }
            out.push(certificate(term.name(), &r.name, segments, failed));
        }
    }
    out
}

fn certificate(term: &str, row: &str, segments: usize, failed: Option<String>) -> Certificate {
    Certificate {
        term: term.into(),
        row: row.into(),
        certified: failed.is_none(),
        detail: failed.unwrap_or_else(|| format!("convex hull, {segments} segments")),
    }
}

/// Whether bounds `b` on a row's value lie within its bounds, to `tol`.
fn within(b: Option<[f64; 2]>, r: &Row, tol: f64) -> bool {
    b.is_some_and(|[lo, hi]| lo >= r.lo - tol * r.scale && hi <= r.hi + tol * r.scale)
}

/// The segments used when `ok` closes on every span, `None` when one does
/// not.
fn close_all(spans: &[Bezier], ok: &mut dyn FnMut(&Bezier) -> bool) -> Option<usize> {
    let mut used = 0;
    for b in spans {
        let mut budget = BUDGET;
        if !closes(b, ok, &mut budget, MAX_DEPTH) {
            return None;
        }
        used += 1 + BUDGET - budget;
    }
    Some(used)
}

/// Certify row `ri` of a pairwise term on two trajectories: segments
/// used, or why not.
fn certify_pair(
    term: &dyn crate::declare::DynPairTerm,
    ri: usize,
    row: &Row,
    a: &Trajectory,
    b: &Trajectory,
    tol: f64,
) -> Result<usize, String> {
    if a.spline.knots != b.spline.knots {
        return Err("the splines have different knots".into());
    }
    let (early, late) = if a.duration <= b.duration {
        (a, b)
    } else {
        (b, a)
    };
    // the later aircraft sits at tau T_e / T_l, not tau: at most this far
    let slack = max_tau_speed(&late.spline) * (1.0 - early.duration / late.duration);
    if slack.is_nan() || slack > SLACK_M {
        return Err(format!(
            "the durations differ ({:.3} s and {:.3} s)",
            a.duration, b.duration
        ));
    }
    let diff = Spline {
        knots: a.spline.knots.clone(),
        control_points: a
            .spline
            .control_points
            .iter()
            .zip(&b.spline.control_points)
            .map(|(p, q)| std::array::from_fn(|c| p[c] - q[c]))
            .collect(),
    };
    let mut ok = |h: &Bezier| {
        within(
            term.hull_bounds(h, slack).get(ri).copied().flatten(),
            row,
            tol,
        )
    };
    let spans = spans(&diff);
    if term
        .hull_bounds(&spans[0], slack)
        .get(ri)
        .copied()
        .flatten()
        .is_none()
    {
        return Err("the row reads more than the difference of the positions".into());
    }
    close_all(&spans, &mut ok).ok_or_else(|| "the hull did not close".to_string())
}

/// Four Bézier control points.
pub type Bezier = [[f64; 3]; 4];

/// The Bézier form of every knot span of `s`, in order.
pub fn spans(s: &Spline) -> Vec<Bezier> {
    let u = s.knots.as_slice();
    let mut out = Vec::new();
    for w in u.windows(2) {
        let (a, b) = (w[0], w[1]);
        if b <= a {
            continue;
        }
        let (pa, pb) = (s.eval(a), s.eval(b));
        let h = (b - a) / 3.0;
        out.push([
            pa.p,
            std::array::from_fn(|c| pa.p[c] + h * pa.d1[c]),
            std::array::from_fn(|c| pb.p[c] - h * pb.d1[c]),
            pb.p,
        ]);
    }
    out
}

/// The two halves of a Bézier segment (de Casteljau at 1/2).
pub fn split(b: &Bezier) -> (Bezier, Bezier) {
    let mid =
        |p: [f64; 3], q: [f64; 3]| -> [f64; 3] { std::array::from_fn(|c| 0.5 * (p[c] + q[c])) };
    let (p01, p12, p23) = (mid(b[0], b[1]), mid(b[1], b[2]), mid(b[2], b[3]));
    let (p012, p123) = (mid(p01, p12), mid(p12, p23));
    let m = mid(p012, p123);
    ([b[0], p01, p012, m], [m, p123, p23, b[3]])
}

/// Whether `ok` closes on segment `b` after at most `budget` further
/// segments of subdivision (depth at most `max_depth`); `budget` is what
/// is left of it afterwards.
pub fn closes(
    b: &Bezier,
    ok: &mut dyn FnMut(&Bezier) -> bool,
    budget: &mut usize,
    max_depth: usize,
) -> bool {
    // an explicit stack: the depth of the recursion is bounded anyway, but
    // the order (left half first) keeps the work deterministic
    let mut stack = vec![(*b, 0usize)];
    while let Some((seg, depth)) = stack.pop() {
        if ok(&seg) {
            continue;
        }
        if depth >= max_depth || *budget < 2 {
            return false;
        }
        *budget -= 2;
        let (l, r) = split(&seg);
        stack.push((r, depth + 1));
        stack.push((l, depth + 1));
    }
    true
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|c| a[c] - b[c])
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// The distance from `p` to the triangle `a b c` (C. Ericson, *Real-Time
/// Collision Detection*, 2005, 5.1.5: the closest point by its Voronoi
/// region).
pub fn point_triangle(p: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    let (ab, ac, ap) = (sub(b, a), sub(c, a), sub(p, a));
    let (d1, d2) = (dot(ab, ap), dot(ac, ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return norm(ap);
    }
    let bp = sub(p, b);
    let (d3, d4) = (dot(ab, bp), dot(ac, bp));
    if d3 >= 0.0 && d4 <= d3 {
        return norm(bp);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return norm(sub(ap, std::array::from_fn(|k| v * ab[k])));
    }
    let cp = sub(p, c);
    let (d5, d6) = (dot(ab, cp), dot(ac, cp));
    if d6 >= 0.0 && d5 <= d6 {
        return norm(cp);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return norm(sub(ap, std::array::from_fn(|k| w * ac[k])));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        let bc = sub(c, b);
        return norm(sub(bp, std::array::from_fn(|k| w * bc[k])));
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    norm(sub(ap, std::array::from_fn(|k| v * ab[k] + w * ac[k])))
}

/// The distance from `p` to the convex hull of four points: zero inside
/// the tetrahedron, else the nearest of its faces (a planar hull, as in
/// two dimensions with every third coordinate zero, is the union of its
/// four triangles, Carathéodory's theorem).
pub fn hull_distance(p: [f64; 3], q: &Bezier) -> f64 {
    let (e1, e2, e3, ep) = (
        sub(q[1], q[0]),
        sub(q[2], q[0]),
        sub(q[3], q[0]),
        sub(p, q[0]),
    );
    let det3 = |a: [f64; 3], b: [f64; 3], c: [f64; 3]| {
        a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
            + a[2] * (b[0] * c[1] - b[1] * c[0])
    };
    let d = det3(e1, e2, e3);
    if d != 0.0 {
        let l1 = det3(ep, e2, e3) / d;
        let l2 = det3(e1, ep, e3) / d;
        let l3 = det3(e1, e2, ep) / d;
        if l1 >= 0.0 && l2 >= 0.0 && l3 >= 0.0 && l1 + l2 + l3 <= 1.0 {
            return 0.0;
        }
    }
    [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)]
        .iter()
        .map(|&(a, b, c)| point_triangle(p, q[a], q[b], q[c]))
        .fold(f64::INFINITY, f64::min)
}

/// The largest distance from `p` to the hull (at a vertex).
pub fn hull_max_distance(p: [f64; 3], q: &Bezier) -> f64 {
    q.iter().map(|&v| norm(sub(v, p))).fold(0.0, f64::max)
}

/// `[min, max]` of coordinate `c` over the hull.
pub fn hull_range(q: &Bezier, c: usize) -> [f64; 2] {
    q.iter().fold([f64::INFINITY, f64::NEG_INFINITY], |r, v| {
        [r[0].min(v[c]), r[1].max(v[c])]
    })
}

/// The largest `|rho'(tau)|` of `s`: the largest norm of the control
/// points of its derivative, `3 (P_{i+1} - P_i) / (u_{i+4} - u_{i+1})`.
pub fn max_tau_speed(s: &Spline) -> f64 {
    let u = s.knots.as_slice();
    s.control_points
        .windows(2)
        .enumerate()
        .map(|(i, w)| {
            let du = u[i + 4] - u[i + 1];
            if du > 0.0 {
                3.0 * norm(sub(w[1], w[0])) / du
            } else {
                0.0
            }
        })
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bezier_spans_reproduce_the_spline_and_halves_reproduce_the_segment() {
        let s = Spline::new(
            (0..8)
                .map(|i| {
                    let x = i as f64;
                    [x * 1000.0, (x * 0.7).sin() * 800.0, 2000.0 + x * x * 10.0]
                })
                .collect(),
        );
        let b = spans(&s);
        assert_eq!(b.len(), 5);
        let bez = |q: &Bezier, t: f64| -> [f64; 3] {
            let w = [
                (1.0 - t).powi(3),
                3.0 * t * (1.0 - t).powi(2),
                3.0 * t * t * (1.0 - t),
                t.powi(3),
            ];
            std::array::from_fn(|c| (0..4).map(|i| w[i] * q[i][c]).sum())
        };
        for (k, q) in b.iter().enumerate() {
            for t in [0.0, 0.3, 0.5, 0.9, 1.0] {
                let tau = (k as f64 + t) / 5.0;
                let d = norm(sub(bez(q, t), s.eval(tau).p));
                assert!(d < 1e-9, "span {k} t {t}: {d}");
            }
            let (l, r) = split(q);
            for t in [0.0, 0.4, 1.0] {
                assert!(norm(sub(bez(&l, t), bez(q, 0.5 * t))) < 1e-9);
                assert!(norm(sub(bez(&r, t), bez(q, 0.5 + 0.5 * t))) < 1e-9);
            }
        }
    }

    #[test]
    fn hull_distances_match_the_geometry() {
        let q: Bezier = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        assert_eq!(hull_distance([0.1, 0.1, 0.1], &q), 0.0);
        assert!((hull_distance([0.0, 0.0, -2.0], &q) - 2.0).abs() < 1e-12);
        assert!((hull_distance([2.0, 0.0, 0.0], &q) - 1.0).abs() < 1e-12);
        let c = 1.0 / 3.0;
        let far = [1.0, 1.0, 1.0];
        let want = norm(sub(far, [c, c, c]));
        assert!((hull_distance(far, &q) - want).abs() < 1e-12);
        // planar: a square in z = 0, a point above its middle and one
        // beside an edge
        let sq: Bezier = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ];
        assert_eq!(hull_distance([0.5, 0.5, 0.0], &sq), 0.0);
        assert!((hull_distance([0.5, 0.5, 3.0], &sq) - 3.0).abs() < 1e-12);
        assert!((hull_distance([0.5, -2.0, 0.0], &sq) - 2.0).abs() < 1e-12);
        assert!((hull_max_distance([0.0, 0.0, 0.0], &sq) - 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(hull_range(&sq, 1), [0.0, 1.0]);
    }

    #[test]
    fn subdivision_closes_on_a_curve_that_clears_a_disc_but_not_its_hull() {
        // an arc bulging towards the origin: its hull comes closer than
        // the curve
        let q: Bezier = [
            [-1000.0, 600.0, 0.0],
            [-300.0, 200.0, 0.0],
            [300.0, 200.0, 0.0],
            [1000.0, 600.0, 0.0],
        ];
        // the curve's closest point to the origin is at t = 1/2: y = 300
        let mut ok = |b: &Bezier| hull_distance([0.0, 0.0, 0.0], b) >= 295.0;
        assert!(!ok(&q));
        let mut budget = 1000;
        assert!(closes(&q, &mut ok, &mut budget, 30));
        assert!(budget < 1000);
        // a bound the curve itself breaks never closes
        let mut bad = |b: &Bezier| hull_distance([0.0, 0.0, 0.0], b) >= 305.0;
        let mut budget = 1000;
        assert!(!closes(&q, &mut bad, &mut budget, 30));
    }
}
