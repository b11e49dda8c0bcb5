//! Continuous minima of a smooth margin between the samples of a grid.
//!
//! A constraint checked on a grid of samples holds at the samples; between
//! them a row's margin can dip below zero (an aircraft passes between two
//! sampled common times closer than d_safe). Every local minimum of the
//! sampled margin that could reach below a threshold is bracketed by the
//! samples on either side of it and minimised there by Brent's method
//! (golden section with parabolic steps; R. P. Brent, *Algorithms for
//! Minimization without Derivatives*, 1973, ch. 5), which needs only values
//! and converges on the smooth margins of the declared terms, and on the
//! margins of acceleration rows, whose second derivative jumps at the
//! spline's knots, by its golden-section steps.

/// A local minimum of a margin: where it is and its value there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dip {
    /// The abscissa (tau, or the common time t in s).
    pub at: f64,
    /// The margin there (scaled units; negative: violated).
    pub margin: f64,
}

/// Signed margin of a row value in scaled units: the distance to the
/// nearer bound, negative outside `[lo, hi]`; `-inf` for NaN.
pub fn margin(lo: f64, hi: f64, scale: f64, value: f64) -> f64 {
    if value.is_nan() {
        return f64::NEG_INFINITY;
    }
    (value - lo).min(hi - value) / scale
}

/// The minimum of `f` on `[a, b]` by Brent's method, to `xtol` in the
/// abscissa: `(x, f(x))`. Deterministic; at most `max_evals` evaluations.
pub fn brent_min(
    mut f: impl FnMut(f64) -> f64,
    a: f64,
    b: f64,
    xtol: f64,
    max_evals: usize,
) -> (f64, f64) {
    const C: f64 = 0.381_966_011_250_105_1; // (3 - sqrt 5) / 2
    let (mut a, mut b) = (a.min(b), a.max(b));
    let mut x = a + C * (b - a);
    let (mut w, mut v) = (x, x);
    let mut fx = f(x);
    let (mut fw, mut fv) = (fx, fx);
    let (mut d, mut e) = (0.0f64, 0.0f64);
    for _ in 1..max_evals {
        let m = 0.5 * (a + b);
        let tol = xtol + 1e-12 * x.abs();
        if (x - m).abs() <= 2.0 * tol - 0.5 * (b - a) {
            break;
        }
        let mut golden = true;
        if e.abs() > tol {
            // parabola through x, w, v
            let r = (x - w) * (fx - fv);
            let mut q = (x - v) * (fx - fw);
            let mut p = (x - v) * q - (x - w) * r;
            q = 2.0 * (q - r);
            if q > 0.0 {
                p = -p;
            }
            q = q.abs();
            if p.abs() < (0.5 * q * e).abs() && p > q * (a - x) && p < q * (b - x) {
                e = d;
                d = p / q;
                let u = x + d;
                if u - a < 2.0 * tol || b - u < 2.0 * tol {
                    d = if x < m { tol } else { -tol };
                }
                golden = false;
            }
        }
        if golden {
            e = if x < m { b - x } else { a - x };
            d = C * e;
        }
        let u = if d.abs() >= tol {
            x + d
        } else if d > 0.0 {
            x + tol
        } else {
            x - tol
        };
        let fu = f(u);
        if fu <= fx {
            if u < x {
                b = x;
            } else {
                a = x;
            }
            (v, fv, w, fw, x, fx) = (w, fw, x, fx, u, fu);
        } else {
            if u < x {
                a = u;
            } else {
                b = u;
            }
            if fu <= fw || w == x {
                (v, fv, w, fw) = (w, fw, u, fu);
            } else if fu <= fv || v == x || v == w {
                (v, fv) = (u, fu);
            }
        }
    }
    (x, fx)
}

/// The samples `i` of `ms` that are local minima of the sampled series
/// (the first of a plateau) and could dip below `threshold` between their
/// neighbours: `ms[i] - max(ms[i-1] - ms[i], ms[i+1] - ms[i]) < threshold`.
/// For a smooth margin the dip below the smallest sample is at most a
/// quarter of the larger neighbour difference; the full difference leaves
/// room for margins whose curvature jumps at knots.
///
/// At an end of the grid there is only one neighbour, and its difference
/// bounds nothing: a margin that starts falling steeply dips within the
/// first interval and is back above the end sample at the second sample.
/// There the difference of the next two samples counts too (the slope
/// beyond the dip): it bounds the dip of a parabola whose vertex lies in
/// the end interval (the dip is at most half the next difference) and of a
/// kink there (`|x - x0|`, the distance of two aircraft that pass through
/// each other).
pub fn candidates(ms: &[f64], threshold: f64) -> Vec<usize> {
    let n = ms.len();
    (0..n)
        .filter(|&i| {
            let left = i == 0 || ms[i] < ms[i - 1];
            let right = i + 1 == n || ms[i] <= ms[i + 1];
            if !(left && right) {
                return false;
            }
            let dl = if i > 0 { ms[i - 1] - ms[i] } else { 0.0 };
            let dr = if i + 1 < n { ms[i + 1] - ms[i] } else { 0.0 };
            let next = match i {
                0 if n >= 3 => (ms[2] - ms[1]).abs(),
                _ if i + 1 == n && n >= 3 => (ms[n - 3] - ms[n - 2]).abs(),
                _ => 0.0,
            };
            let bulge = dl.max(dr).max(next);
            // NaN or -inf margins are minima to report as they are
            let low = ms[i] - bulge;
            low.is_nan() || low < threshold
        })
        .collect()
}

/// The continuous local minima of a margin sampled as `ms` at the
/// increasing abscissae `xs`: for every candidate sample
/// ([`candidates`]), Brent's method on the interval between its
/// neighbours. A minimum never reports more than its sample (a non-finite
/// sample is reported as it is).
pub fn dips(xs: &[f64], ms: &[f64], threshold: f64, mut f: impl FnMut(f64) -> f64) -> Vec<Dip> {
    let n = xs.len();
    let span = xs.last().copied().unwrap_or(0.0) - xs.first().copied().unwrap_or(0.0);
    let xtol = 1e-9 * span.abs().max(1e-300);
    candidates(ms, threshold)
        .into_iter()
        .map(|i| {
            let sample = Dip {
                at: xs[i],
                margin: ms[i],
            };
            if !ms[i].is_finite() || n < 2 {
                return sample;
            }
            let a = xs[i.saturating_sub(1)];
            let b = xs[(i + 1).min(n - 1)];
            let (x, fx) = brent_min(&mut f, a, b, xtol, 60);
            if fx < ms[i] {
                Dip { at: x, margin: fx }
            } else {
                sample
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brent_finds_the_minimum_of_a_smooth_function_and_of_a_kinked_one() {
        let (x, fx) = brent_min(|x| (x - 0.3).powi(2) - 1.0, 0.0, 1.0, 1e-12, 100);
        assert!((x - 0.3).abs() < 1e-7, "{x}");
        assert!((fx + 1.0).abs() < 1e-13);
        let (x, _) = brent_min(|x| (x - 0.71).abs(), 0.5, 1.0, 1e-12, 200);
        assert!((x - 0.71).abs() < 1e-9, "{x}");
        // the minimum at an end of the interval
        let (x, _) = brent_min(|x| x, 2.0, 3.0, 1e-12, 100);
        assert!((x - 2.0).abs() < 1e-9, "{x}");
    }

    #[test]
    fn a_dip_between_samples_is_found_and_a_far_margin_is_skipped() {
        // a parabola dipping to -0.01 at x = 0.55, zero at the samples
        // 0.5 and 0.6 on either side
        let f = |x: f64| 4.0 * (x - 0.55).powi(2) - 0.01;
        let xs: Vec<f64> = (0..=10).map(|i| i as f64 / 10.0).collect();
        let ms: Vec<f64> = xs.iter().map(|&x| f(x)).collect();
        // samples at 0.5 and 0.6 are equal: the plateau's first is the candidate
        let d = dips(&xs, &ms, 0.0, f);
        assert!(d.iter().any(|d| (d.at - 0.55).abs() < 1e-6), "{d:?}");
        let m = d.iter().map(|d| d.margin).fold(f64::INFINITY, f64::min);
        assert!((m - f(0.55)).abs() < 1e-12, "{m}");
        // a margin that stays far above the threshold gives nothing
        let far: Vec<f64> = xs.iter().map(|&x| 5.0 + x * (1.0 - x)).collect();
        assert!(dips(&xs, &far, 0.0, |x| 5.0 + x * (1.0 - x)).is_empty());
    }

    #[test]
    fn a_dip_in_the_first_or_last_interval_is_a_candidate() {
        // falls steeply from the first sample, is back above it at the
        // second: (x - 0.4)^2 - 0.1 on samples 0, 1, 2, ... (dip -0.1 at 0.4)
        let f = |x: f64| (x - 0.4).powi(2) - 0.1;
        let xs: Vec<f64> = (0..=6).map(f64::from).collect();
        let ms: Vec<f64> = xs.iter().map(|&x| f(x)).collect();
        assert!(ms[0] > 0.0 && ms[1] > ms[0], "{ms:?}");
        let d = dips(&xs, &ms, 0.0, f);
        assert!(d.iter().any(|d| (d.at - 0.4).abs() < 1e-6), "{d:?}");
        // the same at the far end
        let g = |x: f64| f(6.0 - x);
        let mg: Vec<f64> = xs.iter().map(|&x| g(x)).collect();
        let d = dips(&xs, &mg, 0.0, g);
        assert!(d.iter().any(|d| (d.at - 5.6).abs() < 1e-6), "{d:?}");
    }

    #[test]
    fn margins_are_signed_and_nan_is_the_worst() {
        assert_eq!(margin(0.0, 10.0, 2.0, 4.0), 2.0);
        assert_eq!(margin(0.0, 10.0, 2.0, 12.0), -1.0);
        assert_eq!(margin(1.0, f64::INFINITY, 1.0, 0.5), -0.5);
        assert_eq!(margin(0.0, 1.0, 1.0, f64::NAN), f64::NEG_INFINITY);
        assert_eq!(candidates(&[1.0, f64::NEG_INFINITY, 1.0], 0.0), vec![1]);
    }
}
