//! The paper's model functions shared by the declared terms
//! ([`crate::builtin`]) and the figures: radar detection (PRD) and the
//! Monte Carlo damage probability, plus the linear maps from control
//! points to spline points that the flat transcription uses.
//!
//! Local variable layout of a point of the flat transcription: `x[3 i + c]`
//! is coordinate `c` of control point `first + i` (i = 0..4) in km, and
//! `x[12]` is the duration T in units of 100 s.

use crate::bspline::{combine, SplinePoint};
use crate::scaling::KM;
use ctp_autodiff::Scalar;

/// Spline point (metres) from four scaled control points at `x[off..off+12]`.
pub fn point_from<S: Scalar>(x: &[S], off: usize, n: &[[f64; 4]; 3]) -> SplinePoint<S> {
    let cps: [[S; 3]; 4] =
        std::array::from_fn(|i| std::array::from_fn(|c| x[off + 3 * i + c] * KM));
    combine(&cps, n)
}

/// Position only (metres) from four scaled control points at
/// `x[off..off+12]`: a third of the work of [`point_from`].
pub fn position_from<S: Scalar>(x: &[S], off: usize, n: &[[f64; 4]; 3]) -> [S; 3] {
    let mut p = [S::from(0.0); 3];
    for i in 0..4 {
        for (c, pc) in p.iter_mut().enumerate() {
            *pc += x[off + 3 * i + c] * n[0][i];
        }
    }
    p.map(|v| v * KM)
}

/// The rows of the linear input map of a point term (see
/// [`ctp_autodiff::LinearTerm`]): `u = [p (3), rho' (3), rho'' (3)]` in metres
/// (the first `3 * orders` of them) from the four scaled control points
/// `x[3 i + c]`, then the duration `x[12]` (scaled) if `K` has room for it.
pub fn spline_inputs<const N: usize, const K: usize>(n: &[[f64; 4]; 3]) -> [[f64; N]; K] {
    let orders = (K / 3).min(3);
    let mut a = [[0.0; N]; K];
    for o in 0..orders {
        for c in 0..3 {
            for i in 0..4 {
                a[3 * o + c][3 * i + c] = n[o][i] * KM;
            }
        }
    }
    if K > 3 * orders && N > 12 {
        a[3 * orders][12] = 1.0;
    }
    a
}

/// A ground radar of the Besada-Portas model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Radar {
    /// Position, m.
    pub position: [f64; 3],
    /// Exponent c1.
    pub c1: f64,
    /// Coefficient c2 (1/m^4).
    pub c2: f64,
    /// Radar cross-section, m^2.
    pub rcs: f64,
}

/// `PRD = 1 - prod_r (1 - P_d,r)` at a spline point (metres).
pub fn prd<S: Scalar>(p: &[S; 3], radars: &[Radar]) -> S {
    let mut keep = S::from(1.0);
    for r in radars {
        let d: [S; 3] = std::array::from_fn(|k| p[k] - r.position[k]);
        let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        let q = r2 * r2 * (r.c2 / r.rcs);
        // q^c1; at q = 0 (on the radar) powf's derivative is undefined
        let qc = if r.c1 == 1.0 {
            q
        } else {
            (q + 1e-300).powf(r.c1)
        };
        let pd = (qc + 1.0).recip();
        keep *= -pd + 1.0;
    }
    -keep + 1.0
}

/// Weapon model for the damage term.
#[derive(Clone, Debug, PartialEq)]
pub struct Weapon {
    /// Target position, m.
    pub target: [f64; 3],
    /// Release-state standard deviations (x, y, h, v, gamma, psi), SI.
    pub sigma: [f64; 6],
    /// Fixed standard-normal samples, same order.
    pub samples: Vec<[f64; 6]>,
    /// Lethal radius L, m.
    pub lethal_radius: f64,
}

/// `(1/n_s) sum_s D_s` for release state `rel` = (x, y, h, v, gamma, psi):
/// vacuum ballistic drop of each perturbed release state (eq 12).
pub fn damage_probability<S: Scalar>(rel: [S; 6], w: &Weapon, g: f64) -> S {
    let mut sum = S::from(0.0);
    for xi in &w.samples {
        let s: [S; 6] = std::array::from_fn(|k| rel[k] + w.sigma[k] * xi[k]);
        let [x, y, h, v, gm, ps] = s;
        let vs = v * gm.sin();
        // fall time; the radicand is floored smoothly (softplus-like,
        // +6e-6 m^2/s^2 at a typical 4e4) so that a release below the
        // target stays finite with finite derivatives
        let q = vs * vs + (h - w.target[2]) * (2.0 * g);
        let q = (q + (q * q + 1.0).sqrt()) * 0.5;
        let ts = (vs + q.sqrt()) / g;
        let vh = v * gm.cos() * ts;
        let ex = x + vh * ps.cos() - w.target[0];
        let ey = y + vh * ps.sin() - w.target[1];
        sum += ((ex * ex + ey * ey) * (-0.5 / (w.lethal_radius * w.lethal_radius))).exp();
    }
    sum / w.samples.len() as f64
}
