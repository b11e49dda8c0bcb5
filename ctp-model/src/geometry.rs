//! Geometry helpers that terms, the flatness map, the problems and the
//! checks share: the Euclidean distance and an `atan2` smooth enough for
//! exact second derivatives (the heading and flight-path angle of the
//! flatness map, MODEL.md eqs 27-31). A leaf module: it uses nothing of the
//! crate.

use ctp_autodiff::Scalar;

/// Euclidean distance in 3-D.
pub fn dist3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// `atan2(y, x)` with finite first and second derivatives everywhere but
/// the origin. (num-dual's `atan2` differentiates `atan(y / x)`, which is
/// NaN on the y axis: motion due north.) By octant
/// ([`ctp_autodiff::trace::atan2_by_octant`]): `atan(y / x)` (plus or
/// minus pi for `x < 0`) where `|x| >= |y|`, `±pi/2 - atan(x / y)`
/// elsewhere, so that the division is never by the smaller component; the
/// cost is num-dual's (one division, one `atan`). At the origin it returns
/// 0 with zero derivatives. Recorded for export
/// ([`ctp_autodiff::trace`]) it is the exact `atan2`.
pub fn smooth_atan2<S: Scalar>(y: S, x: S) -> S {
    ctp_autodiff::trace::atan2(y, x).unwrap_or_else(|| ctp_autodiff::trace::atan2_by_octant(y, x))
}
