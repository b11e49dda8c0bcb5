//! The flatness map (eqs 27-29, corrected as in MODEL.md) and the aircraft
//! dynamics (eqs 14-15).
//!
//! The state x = (x, y, h, v, gamma, psi) and controls u = (mu, n_x, n_h) are
//! algebraic functions of the flat output rho(tau), its first two
//! tau-derivatives and the duration T.

use crate::bspline::SplinePoint;
use crate::geometry::smooth_atan2;
use ctp_autodiff::Scalar;

/// State and controls recovered from the flat outputs, in SI units.
#[derive(Clone, Copy, Debug)]
pub struct FlatState<S> {
    /// Position (x, y, h), m.
    pub pos: [S; 3],
    /// Speed v, m/s.
    pub v: S,
    /// Flight-path angle gamma, rad.
    pub gamma: S,
    /// Heading psi from +x towards +y, rad.
    pub psi: S,
    /// Longitudinal load factor n_x.
    pub n_x: S,
    /// `A = n_h cos(mu)`: the smooth form of the normal load and bank.
    pub a: S,
    /// `B = n_h sin(mu)`.
    pub b: S,
}

impl<S: Scalar> FlatState<S> {
    /// Normal load factor `n_h = sqrt(A^2 + B^2)` (not smooth at 0: the
    /// model constrains `A^2 + B^2` instead).
    pub fn n_h(&self) -> S {
        (self.a * self.a + self.b * self.b).sqrt()
    }
    /// Bank angle `mu = atan2(B, A)` (undefined at n_h = 0: for people only).
    pub fn mu(&self) -> S {
        smooth_atan2(self.b, self.a)
    }
}

/// Relative floor (squared) of the horizontal speed in the flatness map.
const S_FLOOR2: f64 = 1e-10;

/// The corrected flatness map. `pt` holds rho and its tau-derivatives in
/// metres, `t` is the duration T in seconds, `g` gravity.
pub fn flat_state<S: Scalar>(pt: &SplinePoint<S>, t: S, g: f64) -> FlatState<S> {
    flat_map::<S, true>(pt, t, g)
}

/// [`flat_state`] without the heading (`psi` is NaN): the speed, the
/// flight-path angle and the controls, bit for bit as there, for what
/// reads only those (the forward integration's controls).
pub fn flat_controls<S: Scalar>(pt: &SplinePoint<S>, t: S, g: f64) -> FlatState<S> {
    flat_map::<S, false>(pt, t, g)
}

/// The flatness map, with the heading when `HEADING`.
fn flat_map<S: Scalar, const HEADING: bool>(pt: &SplinePoint<S>, t: S, g: f64) -> FlatState<S> {
    let [xd, yd, hd] = pt.d1;
    let [xdd, ydd, hdd] = pt.d2;
    // s = |(x', y')| with a floor of 1e-5 V: vertical flight (s = 0), where
    // heading and bank are undefined, stays finite with finite
    // derivatives; the floor changes s by under 2e-7 relative at gamma =
    // 89 deg and by 5e-11 in level flight.
    let h2 = hd * hd;
    let s2 = xd * xd + yd * yd + (xd * xd + yd * yd + h2) * S_FLOOR2;
    let s = s2.sqrt();
    let vv = (xd * xd + yd * yd + h2).sqrt(); // V = |rho'|
    let v = vv / t;
    let gamma = smooth_atan2(hd, s);
    let psi = if HEADING {
        smooth_atan2(yd, xd)
    } else {
        S::from(f64::NAN)
    };
    let vd = (xd * xdd + yd * ydd + hd * hdd) / vv; // V'
    let sd = (xd * xdd + yd * ydd) / s; // s'
    let gammad = (hdd * s - hd * sd) / (s2 + h2);
    let psid = (xd * ydd - yd * xdd) / s2;
    let gt2 = t * t * g;
    let n_x = vd / gt2 + gamma.sin();
    let cg = gamma.cos();
    let a = (vv * gammad) / gt2 + cg;
    let b = vv * psid * cg / gt2;
    FlatState {
        pos: pt.p,
        v,
        gamma,
        psi,
        n_x,
        a,
        b,
    }
}

/// Aircraft state (x, y, h, v, gamma, psi).
pub type State = [f64; 6];

/// Controls in the smooth form (A, n_x, B) with A = n_h cos mu, B = n_h sin mu.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Controls {
    /// n_h cos(mu).
    pub a: f64,
    /// n_x.
    pub n_x: f64,
    /// n_h sin(mu).
    pub b: f64,
}

impl Controls {
    /// From the paper's (mu, n_x, n_h).
    pub fn from_mu(mu: f64, n_x: f64, n_h: f64) -> Self {
        Self {
            a: n_h * mu.cos(),
            n_x,
            b: n_h * mu.sin(),
        }
    }
}

/// Eqs (14)-(15): true-time dynamics xdot = f(x, u).
pub fn dynamics(x: &State, u: &Controls, g: f64) -> State {
    let [_, _, _, v, gamma, psi] = *x;
    let (cg, sg) = (gamma.cos(), gamma.sin());
    [
        v * cg * psi.cos(),
        v * cg * psi.sin(),
        v * sg,
        g * (u.n_x - sg),
        g / v * (u.a - cg),
        g * u.b / (v * cg),
    ]
}

/// One classical RK4 step of `xdot = f(t, x)`.
pub fn rk4_step(x: &State, t: f64, dt: f64, f: &dyn Fn(f64, &State) -> State) -> State {
    let add = |a: &State, k: &State, s: f64| -> State { std::array::from_fn(|i| a[i] + s * k[i]) };
    let k1 = f(t, x);
    let k2 = f(t + dt / 2.0, &add(x, &k1, dt / 2.0));
    let k3 = f(t + dt / 2.0, &add(x, &k2, dt / 2.0));
    let k4 = f(t + dt, &add(x, &k3, dt));
    std::array::from_fn(|i| x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

/// Wrap an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let mut w = a.rem_euclid(2.0 * std::f64::consts::PI);
    if w > std::f64::consts::PI {
        w -= 2.0 * std::f64::consts::PI;
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_controls_alone_are_the_flat_state_without_the_heading() {
        for (i, d1) in [[120.0, 80.0, 5.0], [0.0, 0.0, 30.0], [-50.0, 3.0, -9.0]]
            .into_iter()
            .enumerate()
        {
            let pt = SplinePoint {
                p: [1.0, 2.0, 3.0],
                d1: d1.map(|v| v * 100.0),
                d2: [7.0 * i as f64, -40.0, 11.0].map(|v| v * 100.0),
            };
            let (a, b) = (
                flat_state(&pt, 110.0, 9.81),
                flat_controls(&pt, 110.0, 9.81),
            );
            let bits = |s: &FlatState<f64>| [s.v, s.gamma, s.n_x, s.a, s.b].map(f64::to_bits);
            assert_eq!(bits(&a), bits(&b));
            assert!(b.psi.is_nan() && a.psi.is_finite());
        }
    }
}
