//! The paper's building blocks as reusable [`Term`]s.
//!
//! Every term reads a few scaled decision variables (control points in km,
//! durations in units of 100 s, see [`crate::scaling`]), works in SI units
//! inside, and returns scaled rows (km, 100 m/s, rad, g). A term that needs
//! the spline at a fixed virtual time stores the basis values there
//! ([`BasisAt`]) and reads the four control points that are nonzero there.
//!
//! Local variable layout of the point terms: `x[3 i + c]` is coordinate `c`
//! of control point `first + i` (i = 0..4), and `x[12]` is the duration T.

use crate::bspline::{combine, BasisAt, Knots, SplinePoint};
use crate::flatness::flat_state;
use crate::scaling::{KM, SPEED, TIME};
use ctp_autodiff::{LinearTerm, Out, Scalar, Term};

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

/// The spline point from the inputs of [`spline_inputs`] (`rho''` zero
/// when only position and first derivative are inputs).
fn point_of<S: Scalar>(u: &[S]) -> SplinePoint<S> {
    let z = S::from(0.0);
    let get = |o: usize, c: usize| if 3 * o + c < u.len() { u[3 * o + c] } else { z };
    SplinePoint {
        p: std::array::from_fn(|c| get(0, c)),
        d1: std::array::from_fn(|c| get(1, c)),
        d2: std::array::from_fn(|c| get(2, c)),
    }
}

/// atan2(cross(a, b), dot(a, b)): the wrapped angle from b to a, smooth.
pub fn angle_between<S: Scalar>(a: [S; 2], b: [S; 2]) -> S {
    let cross = a[0] * b[1] - a[1] * b[0];
    let dot = a[0] * b[0] + a[1] * b[1];
    cross.atan2(dot)
}

/// Table 1 rows (scaled) of a state in SI units: 0 `h` (km), 1 `v`
/// (100 m/s), 2 `gamma` (rad), 3 `mu_hi` `A sin(mu_hi) - B cos(mu_hi)`,
/// 4 `mu_lo` `B cos(mu_lo) - A sin(mu_lo)`, 5 `n_x`, 6 `A^2 + B^2`.
/// Shared by the flat [`EnvelopeTerm`] and the collocation terms.
#[allow(clippy::too_many_arguments)]
pub fn envelope_rows<S: Scalar>(h: S, v: S, gamma: S, n_x: S, a: S, b: S, mu: [f64; 2]) -> [S; 7] {
    let [lo, hi] = mu;
    [
        h / KM,
        v / SPEED,
        gamma,
        a * hi.sin() - b * hi.cos(),
        b * lo.cos() - a * lo.sin(),
        n_x,
        a * a + b * b,
    ]
}

/// Bounds of the [`envelope_rows`] from Table 1 (scaled units).
pub fn envelope_bounds(lim: &crate::mission::Limits) -> [(f64, f64); 7] {
    let inf = f64::INFINITY;
    let nh_lo = if lim.n_h[0] > 0.0 {
        lim.n_h[0] * lim.n_h[0]
    } else {
        -inf
    };
    [
        (lim.h[0] / KM, lim.h[1] / KM),
        (lim.v[0] / SPEED, lim.v[1] / SPEED),
        (lim.gamma[0], lim.gamma[1]),
        (0.0, inf),
        (0.0, inf),
        (lim.n_x[0], lim.n_x[1]),
        (nh_lo, lim.n_h[1] * lim.n_h[1]),
    ]
}

/// Distance (km) of a point (m) from a hemispherical threat centre (eq 4).
pub fn threat_distance<S: Scalar>(p: &[S; 3], c: &[f64; 3]) -> S {
    let d: [S; 3] = std::array::from_fn(|k| (p[k] - c[k]) / KM);
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

/// Horizontal distance (km) of a point (m) from a no-fly-zone axis (eq 5).
pub fn nofly_distance<S: Scalar>(p: &[S; 3], c: &[f64; 2]) -> S {
    let dx = (p[0] - c[0]) / KM;
    let dy = (p[1] - c[1]) / KM;
    (dx * dx + dy * dy).sqrt()
}

/// Initial-condition rows (all `== 0`, see [`InitialTerm`]) of a state in
/// SI units with horizontal flight direction `dir` (any length) and
/// controls `(n_x, A, B)`.
#[allow(clippy::too_many_arguments)]
pub fn initial_rows<S: Scalar>(
    pos: [S; 3],
    v: S,
    gamma: S,
    dir: [S; 2],
    n_x: S,
    a: S,
    b: S,
    ic: &InitialTerm,
) -> [S; 9] {
    let dir0 = [S::from(ic.heading.cos()), S::from(ic.heading.sin())];
    [
        (pos[0] - ic.position[0]) / KM,
        (pos[1] - ic.position[1]) / KM,
        (pos[2] - ic.position[2]) / KM,
        (v - ic.speed) / SPEED,
        gamma - ic.gamma,
        angle_between(dir, dir0),
        n_x - ic.controls.n_x,
        a - ic.controls.a,
        b - ic.controls.b,
    ]
}

/// Terminal-condition rows (see [`TerminalTerm`]) of a state in SI units
/// with horizontal flight direction `dir` (any length).
pub fn terminal_rows<S: Scalar>(
    pos: [S; 3],
    v: S,
    gamma: S,
    dir: [S; 2],
    tc: &TerminalTerm,
) -> [S; 6] {
    let to_target = [-pos[0] + tc.target[0], -pos[1] + tc.target[1]];
    [
        (pos[0] - tc.aar_center[0]) / KM,
        (pos[1] - tc.aar_center[1]) / KM,
        (pos[2] - tc.aar_center[2]) / KM,
        (v - tc.release_speed) / SPEED,
        gamma - tc.release_gamma,
        angle_between(dir, to_target),
    ]
}

/// Area bounds: rows x, y in km (bounds from `area`).
#[derive(Clone, Debug)]
pub struct AreaTerm {
    /// Basis at the collocation point.
    pub basis: BasisAt,
}

impl Term<12> for AreaTerm {
    fn outputs(&self) -> usize {
        2
    }
    fn eval<S: Scalar>(&self, x: &[S; 12], out: &mut Out<'_, S>) {
        let p = position_from(x, 0, &self.basis.n);
        out.set(0, p[0] / KM);
        out.set(1, p[1] / KM);
    }
}

/// Table 1 limits at one collocation point. Rows:
/// 0 `h` (km), 1 `v` (100 m/s), 2 `gamma` (rad),
/// 3 `mu_hi`: `A sin(mu_hi) - B cos(mu_hi) >= 0`,
/// 4 `mu_lo`: `B cos(mu_lo) - A sin(mu_lo) >= 0` (the smooth bank limits),
/// 5 `n_x`, 6 `n_h^2 = A^2 + B^2` (smooth at zero g).
#[derive(Clone, Debug)]
pub struct EnvelopeTerm {
    /// Basis at the collocation point.
    pub basis: BasisAt,
    /// Gravity.
    pub g: f64,
    /// Bank limits (rad), |mu| < 90 deg.
    pub mu: [f64; 2],
}

impl EnvelopeTerm {
    /// Row names in order (suffixes).
    pub const ROWS: [&'static str; 7] = ["h", "v", "gamma", "mu_hi", "mu_lo", "n_x", "n_h"];
}

/// Inputs `[rho' (3), rho'' (3), T, h]`: the rows do not read the
/// horizontal position.
impl LinearTerm<13, 8> for EnvelopeTerm {
    fn outputs(&self) -> usize {
        7
    }
    fn inputs(&self) -> [[f64; 13]; 8] {
        let full: [[f64; 13]; 10] = spline_inputs(&self.basis.n);
        [
            full[3], full[4], full[5], full[6], full[7], full[8], full[9], full[2],
        ]
    }
    fn eval<S: Scalar>(&self, u: &[S; 8], out: &mut Out<'_, S>) {
        let z = S::from(0.0);
        let pt = SplinePoint {
            p: [z, z, u[7]],
            d1: [u[0], u[1], u[2]],
            d2: [u[3], u[4], u[5]],
        };
        let st = flat_state(&pt, u[6] * TIME, self.g);
        let rows = envelope_rows(st.pos[2], st.v, st.gamma, st.n_x, st.a, st.b, self.mu);
        for (i, r) in rows.into_iter().enumerate() {
            out.set(i, r);
        }
    }
}

/// Hemispherical threats (eq 4): one row per threat, `|rho - c_i|` in km.
#[derive(Clone, Debug)]
pub struct ThreatTerm {
    /// Basis at the collocation point.
    pub basis: BasisAt,
    /// Threat centres, m.
    pub centers: Vec<[f64; 3]>,
}

/// Inputs: the position.
impl LinearTerm<12, 3> for ThreatTerm {
    fn outputs(&self) -> usize {
        self.centers.len()
    }
    fn inputs(&self) -> [[f64; 12]; 3] {
        spline_inputs(&self.basis.n)
    }
    fn eval<S: Scalar>(&self, p: &[S; 3], out: &mut Out<'_, S>) {
        for (i, c) in self.centers.iter().enumerate() {
            out.set(i, threat_distance(p, c));
        }
    }
}

/// No-fly zones (eq 5, infinite vertical cylinders): one row per zone,
/// horizontal distance in km.
#[derive(Clone, Debug)]
pub struct NoFlyTerm {
    /// Basis at the collocation point.
    pub basis: BasisAt,
    /// Zone centres (x, y), m.
    pub centers: Vec<[f64; 2]>,
}

/// Inputs: the position.
impl LinearTerm<12, 3> for NoFlyTerm {
    fn outputs(&self) -> usize {
        self.centers.len()
    }
    fn inputs(&self) -> [[f64; 12]; 3] {
        spline_inputs(&self.basis.n)
    }
    fn eval<S: Scalar>(&self, p: &[S; 3], out: &mut Out<'_, S>) {
        for (i, c) in self.centers.iter().enumerate() {
            out.set(i, nofly_distance(p, c));
        }
    }
}

/// Number of control points of the later vehicle a [`SeparationTerm`] reads.
pub const SEP_WINDOW: usize = 6;

/// Collision avoidance (eq 7) at the common true time
/// `t_n = frac * T_early` (frac = n / N_c): the earlier vehicle sits at the
/// fixed `tau = frac`, the later one at `tau = frac T_early / T_late`, a tau
/// that moves with both durations, so its spline is evaluated at a dual tau.
///
/// Local variables: 0..12 the earlier vehicle's four control points at
/// `frac`, 12 `T_early`, 13..31 six consecutive control points
/// `late_first..late_first+6` of the later vehicle, 31 `T_late`. While tau
/// stays on the three spans those six points cover, the row is exact; if an
/// iterate moves it beyond, the nearest span's cubic is extrapolated (smooth),
/// and the model is rebuilt around the new tau at the next grid. The fine-grid
/// check is independent of this window.
#[derive(Clone, Debug)]
pub struct SeparationTerm {
    /// Basis of the earlier vehicle at `frac`.
    pub early: BasisAt,
    /// n / N_c.
    pub frac: f64,
    /// Knots of the later vehicle.
    pub late_knots: Knots,
    /// First control point of the window.
    pub late_first: usize,
}

impl SeparationTerm {
    /// Window start for a later vehicle whose tau is near `tau`.
    pub fn window_for(knots: &Knots, tau: f64) -> usize {
        let max_first = knots.num_control_points() - SEP_WINDOW;
        knots.span(tau).saturating_sub(1).min(max_first)
    }
}

impl SeparationTerm {
    /// The span of the later vehicle at `tau`, kept inside the window:
    /// spans whose four points lie in it are `late_first ..= late_first + 2`.
    fn late_span(&self, tau: f64) -> usize {
        self.late_knots
            .span(tau)
            .clamp(self.late_first, self.late_first + SEP_WINDOW - 4)
    }
}

/// Inputs `[p_early (3, m), T_early, T_late, the four control points of the
/// later vehicle's current span (12)]`: 17 of the 32 variables, the span
/// chosen at the point (the other two window points have zero derivatives
/// there).
impl LinearTerm<32, 17> for SeparationTerm {
    fn outputs(&self) -> usize {
        1
    }
    fn inputs(&self) -> [[f64; 32]; 17] {
        self.map_for_span(self.late_first)
    }
    /// One piece per span of the window.
    fn pieces(&self) -> usize {
        SEP_WINDOW - 3
    }
    fn inputs_of(&self, p: usize) -> [[f64; 32]; 17] {
        self.map_for_span(self.late_first + p)
    }
    fn piece(&self, x: &[f64; 32]) -> usize {
        self.late_span(x[12] / x[31] * self.frac) - self.late_first
    }
    fn eval<S: Scalar>(&self, u: &[S; 17], out: &mut Out<'_, S>) {
        let tau = u[3] / u[4] * self.frac;
        let n = self
            .late_knots
            .basis_values(self.late_span(tau.real()), tau);
        let mut pl = [S::from(0.0); 3];
        for (i, ni) in n.iter().enumerate() {
            for (c, p) in pl.iter_mut().enumerate() {
                *p += u[5 + 3 * i + c] * *ni;
            }
        }
        let d: [S; 3] = std::array::from_fn(|k| (u[k] - pl[k] * KM) / KM);
        out.set(0, (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt());
    }
}

impl SeparationTerm {
    fn map_for_span(&self, span: usize) -> [[f64; 32]; 17] {
        let pe: [[f64; 12]; 3] = spline_inputs(&self.early.n);
        let mut a = [[0.0; 32]; 17];
        for c in 0..3 {
            a[c][..12].copy_from_slice(&pe[c]);
        }
        a[3][12] = 1.0;
        a[4][31] = 1.0;
        let off = 13 + 3 * (span - self.late_first);
        for k in 0..12 {
            a[5 + k][off + k] = 1.0;
        }
        a
    }
}

/// Initial conditions Phi_0 (eq 24) at tau = 0, all rows `== 0`:
/// position (km) minus IP, v - v0 (100 m/s), gamma - gamma0, heading
/// difference as atan2(cross, dot), n_x - n_x0, A - A0, B - B0.
#[derive(Clone, Debug)]
pub struct InitialTerm {
    /// Basis at tau = 0.
    pub basis: BasisAt,
    /// Gravity.
    pub g: f64,
    /// IP, m.
    pub position: [f64; 3],
    /// Initial speed, m/s.
    pub speed: f64,
    /// Initial flight-path angle, rad.
    pub gamma: f64,
    /// Initial heading, rad.
    pub heading: f64,
    /// Initial controls in smooth form.
    pub controls: crate::flatness::Controls,
}

impl InitialTerm {
    /// Row names (suffixes).
    pub const ROWS: [&'static str; 9] =
        ["x", "y", "h", "speed", "gamma", "heading", "n_x", "A", "B"];
}

impl Term<13> for InitialTerm {
    fn outputs(&self) -> usize {
        9
    }
    fn eval<S: Scalar>(&self, x: &[S; 13], out: &mut Out<'_, S>) {
        let pt = point_from(x, 0, &self.basis.n);
        let st = flat_state(&pt, x[12] * TIME, self.g);
        let dir = [pt.d1[0], pt.d1[1]];
        let rows = initial_rows(st.pos, st.v, st.gamma, dir, st.n_x, st.a, st.b, self);
        for (i, r) in rows.into_iter().enumerate() {
            out.set(i, r);
        }
    }
}

/// Terminal conditions (eq 6 and section 2.1) at tau = 1. Rows: position
/// minus the AAR centre (km, within the half widths), v - v_r (100 m/s),
/// gamma - gamma_r (rad), and the release-heading error: the angle between
/// the flight direction and the direction to the target (rad).
#[derive(Clone, Debug)]
pub struct TerminalTerm {
    /// Basis at tau = 1.
    pub basis: BasisAt,
    /// Gravity.
    pub g: f64,
    /// AAR centre, m.
    pub aar_center: [f64; 3],
    /// Target (x, y), m.
    pub target: [f64; 2],
    /// Release speed, m/s.
    pub release_speed: f64,
    /// Release flight-path angle, rad.
    pub release_gamma: f64,
}

impl TerminalTerm {
    /// Row names (suffixes).
    pub const ROWS: [&'static str; 6] = ["x", "y", "h", "speed", "gamma", "heading"];
}

impl Term<13> for TerminalTerm {
    fn outputs(&self) -> usize {
        6
    }
    fn eval<S: Scalar>(&self, x: &[S; 13], out: &mut Out<'_, S>) {
        let pt = point_from(x, 0, &self.basis.n);
        let st = flat_state(&pt, x[12] * TIME, self.g);
        let rows = terminal_rows(st.pos, st.v, st.gamma, [pt.d1[0], pt.d1[1]], self);
        for (i, r) in rows.into_iter().enumerate() {
            out.set(i, r);
        }
    }
}

/// Timing (eq 8): `T_b - T_a` in units of 100 s (bounds give simultaneous,
/// tight or loose sequence). Local variables: `[T_a, T_b]`.
#[derive(Clone, Debug)]
pub struct TimingTerm;

impl Term<2> for TimingTerm {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 2], out: &mut Out<'_, S>) {
        out.set(0, x[1] - x[0]);
    }
}

/// Time cost `w_t T / Gamma` (eq 10). Local variable: `[T]`.
#[derive(Clone, Debug)]
pub struct TimeCost {
    /// w_t.
    pub weight: f64,
    /// Gamma_j, s.
    pub gamma_s: f64,
}

impl Term<1> for TimeCost {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 1], out: &mut Out<'_, S>) {
        out.set(0, x[0] * (TIME * self.weight / self.gamma_s));
    }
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
        let pd = (q.powf(r.c1) + 1.0).recip();
        keep *= -pd + 1.0;
    }
    -keep + 1.0
}

/// Radar detection cost at one collocation point: `w_r * omega_n * PRD`,
/// with omega_n the trapezoid weight of point n on [0, 1] (eq 11 in virtual
/// time). Reads the four control points at that point.
#[derive(Clone, Debug)]
pub struct RadarCost {
    /// Basis at the collocation point.
    pub basis: BasisAt,
    /// w_r times the trapezoid weight.
    pub weight: f64,
    /// The radars.
    pub radars: Vec<Radar>,
}

/// Inputs: the position.
impl LinearTerm<12, 3> for RadarCost {
    fn outputs(&self) -> usize {
        1
    }
    fn inputs(&self) -> [[f64; 12]; 3] {
        spline_inputs(&self.basis.n)
    }
    fn eval<S: Scalar>(&self, p: &[S; 3], out: &mut Out<'_, S>) {
        out.set(0, prd(p, &self.radars) * self.weight);
    }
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
        let ts = (vs + (vs * vs + (h - w.target[2]) * (2.0 * g)).sqrt()) / g;
        let vh = v * gm.cos() * ts;
        let ex = x + vh * ps.cos() - w.target[0];
        let ey = y + vh * ps.sin() - w.target[1];
        sum += ((ex * ex + ey * ey) * (-0.5 / (w.lethal_radius * w.lethal_radius))).exp();
    }
    sum / w.samples.len() as f64
}

/// Damage cost `w_d J_dest = w_d (1 - mean D_s)` at the terminal state.
#[derive(Clone, Debug)]
pub struct DamageCost {
    /// Basis at tau = 1.
    pub basis: BasisAt,
    /// Gravity.
    pub g: f64,
    /// w_d.
    pub weight: f64,
    /// Weapon model.
    pub weapon: Weapon,
}

/// Inputs `[p, rho', T]` (the release state needs no `rho''`).
impl LinearTerm<13, 7> for DamageCost {
    fn outputs(&self) -> usize {
        1
    }
    fn inputs(&self) -> [[f64; 13]; 7] {
        spline_inputs(&self.basis.n)
    }
    fn eval<S: Scalar>(&self, u: &[S; 7], out: &mut Out<'_, S>) {
        let st = flat_state(&point_of(&u[..6]), u[6] * TIME, self.g);
        let rel = [st.pos[0], st.pos[1], st.pos[2], st.v, st.gamma, st.psi];
        out.set(
            0,
            (-damage_probability(rel, &self.weapon, self.g) + 1.0) * self.weight,
        );
    }
}
