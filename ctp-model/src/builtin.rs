//! Every term of MODEL.md as one declaration ([`crate::declare`]).
//!
//! Each is stated once, against the aircraft's state in SI units; the flat
//! NLP, the collocation baseline, the fine-grid check and refinement are
//! derived from these declarations.
//!
//! Distance rows are `|d| - R >= 0` (metres) wherever `|d| >= R / 2` and a
//! C^2 continuation in `|d|^2` inside (`clearance`), so they are smooth
//! everywhere, at zero distance too. (MODEL.md's squared form `(|d|^2 -
//! R^2) / (2 R)` is smooth too, but its curvature along `d` slowed Ipopt
//! 3.7x on scenario 1: 173 against 47 iterations.) Angle differences are
//! `atan2(cross, dot)` through [`smooth_atan2`]; the bank limits are the
//! smooth form `A sin(mu_hi) - B cos(mu_hi) >= 0` and
//! `B cos(mu_lo) - A sin(mu_lo) >= 0`, and the normal load is bounded as
//! `n_h^2 = A^2 + B^2`.

use crate::certify::{hull_distance, hull_max_distance, hull_range};
use crate::declare::{
    durations_term, pair_term, vehicle_term, DurationsTerm, Kind, Motion, PairTerm, Position, Row,
    TermSet, VehicleAt, VehicleTerm, Velocity,
};
use crate::declare::{Duration, Full};
use crate::geometry::smooth_atan2;
use crate::mission::{Mission, Timing};
use crate::scaling::{KM, SPEED, TIME};
use crate::terms::{damage_probability, prd, Radar, Weapon};
use ctp_autodiff::{Out, Scalar};

/// The built-in terms of a mission, in the order of the NLP.
pub fn mission_terms(ms: &Mission) -> TermSet {
    let mut t = TermSet::default();
    t.vehicle.push(vehicle_term(Area {
        x: ms.area[0],
        y: ms.area[1],
    }));
    t.vehicle.push(vehicle_term(Envelope::new(ms)));
    for z in &ms.threats {
        t.vehicle.push(vehicle_term(Threat {
            name: format!("threat.{}", z.name),
            center: z.center,
            radius: z.radius,
        }));
    }
    for z in &ms.no_fly_zones {
        t.vehicle.push(vehicle_term(NoFly {
            name: format!("nofly.{}", z.name),
            center: z.center,
            radius: z.radius,
        }));
    }
    t.vehicle.push(vehicle_term(Initial::new(ms)));
    t.vehicle.push(vehicle_term(Terminal::new(ms)));
    let [wt, wr, wd] = ms.weights;
    t.vehicle.push(vehicle_term(TimeCost {
        weight: wt,
        gamma_s: ms.vehicles.iter().map(|v| v.gamma_s).collect(),
    }));
    let radars = ms.radar_models();
    if !radars.is_empty() && wr != 0.0 {
        t.vehicle
            .push(vehicle_term(RadarCost { weight: wr, radars }));
    }
    if wd != 0.0 {
        t.vehicle.push(vehicle_term(DamageCost {
            weight: wd,
            g: ms.g,
            weapons: (0..ms.vehicles.len()).map(|j| ms.weapon_for(j)).collect(),
        }));
    }
    if ms.vehicles.len() > 1 {
        t.pair.push(pair_term(Separation {
            d_safe: ms.safety_radius,
        }));
        t.durations.push(durations_term(TimingRows::new(ms)));
    }
    t
}

/// Area bounds (MODEL.md): `x in area.x`, `y in area.y`.
#[derive(Clone, Debug)]
pub struct Area {
    /// `[x_min, x_max]`, m.
    pub x: [f64; 2],
    /// `[y_min, y_max]`, m.
    pub y: [f64; 2],
}

impl VehicleTerm for Area {
    type Inputs = Position;
    fn name(&self) -> &str {
        "area"
    }
    fn kind(&self) -> Kind {
        Kind::Path
    }
    fn rows(&self, _j: usize) -> Vec<Row> {
        vec![
            Row::between("area.x", self.x[0], self.x[1])
                .scale(KM)
                .unit("m"),
            Row::between("area.y", self.y[0], self.y[1])
                .scale(KM)
                .unit("m"),
        ]
    }
    fn eval<S: Scalar>(&self, _j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        out.set(0, s.pos[0]);
        out.set(1, s.pos[1]);
    }
    fn hull_bounds(&self, _j: usize, hull: &[[f64; 3]; 4]) -> Vec<Option<[f64; 2]>> {
        vec![Some(hull_range(hull, 0)), Some(hull_range(hull, 1))]
    }
}

/// Table 1 (the flight envelope): h, v, gamma, the smooth bank limits,
/// n_x and `n_h^2`.
#[derive(Clone, Debug)]
pub struct Envelope {
    rows: Vec<Row>,
    mu: [f64; 2],
}

impl Envelope {
    /// Row names in order.
    pub const ROWS: [&'static str; 7] = ["h", "v", "gamma", "mu_hi", "mu_lo", "n_x", "n_h"];

    /// From the mission's limits.
    pub fn new(ms: &Mission) -> Self {
        let l = &ms.limits;
        let inf = f64::INFINITY;
        let nh_lo = if l.n_h[0] > 0.0 {
            l.n_h[0] * l.n_h[0]
        } else {
            -inf
        };
        let rows = vec![
            Row::between("h", l.h[0], l.h[1]).scale(KM).unit("m"),
            Row::between("v", l.v[0], l.v[1]).scale(SPEED).unit("m/s"),
            Row::between("gamma", l.gamma[0], l.gamma[1]).unit("rad"),
            Row::at_least("mu_hi", 0.0).unit("g (A sin mu_hi - B cos mu_hi)"),
            Row::at_least("mu_lo", 0.0).unit("g (B cos mu_lo - A sin mu_lo)"),
            Row::between("n_x", l.n_x[0], l.n_x[1]).unit("g"),
            Row::between("n_h", nh_lo, l.n_h[1] * l.n_h[1]).unit("g^2 (n_h^2)"),
        ];
        Self { rows, mu: l.mu }
    }
}

impl VehicleTerm for Envelope {
    type Inputs = Motion;
    fn name(&self) -> &str {
        "envelope"
    }
    fn kind(&self) -> Kind {
        Kind::Path
    }
    fn rows(&self, _j: usize) -> Vec<Row> {
        self.rows.clone()
    }
    fn eval<S: Scalar>(&self, _j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        let [lo, hi] = self.mu;
        out.set(0, s.pos[2]);
        out.set(1, s.v);
        out.set(2, s.gamma);
        out.set(3, s.a * hi.sin() - s.b * hi.cos());
        out.set(4, s.b * lo.cos() - s.a * lo.sin());
        out.set(5, s.n_x);
        out.set(6, s.a * s.a + s.b * s.b);
    }
    fn hull_bounds(&self, _j: usize, hull: &[[f64; 3]; 4]) -> Vec<Option<[f64; 2]>> {
        // the altitude alone reads only the position
        let mut b = vec![None; self.rows.len()];
        b[0] = Some(hull_range(hull, 2));
        b
    }
}

/// The distance row `|d| - R` (m) wherever `|d| >= R / 2`, so on the whole
/// feasible side and near the boundary it is the plain distance, with no
/// curvature along `d`. Inside `R / 2` it continues as the second-order
/// Taylor polynomial of `sqrt` in `s = |d|^2` about `s_0 = R^2 / 4`: the row
/// is C^2 in `d`, increasing in `s`, and finite with finite derivatives at
/// `d = 0` (MODEL.md's degenerate geometry), where `sqrt` is not.
fn clearance<S: Scalar>(d: &[S], r: f64) -> S {
    let mut s = S::from(0.0);
    for &c in d {
        s += c * c;
    }
    let r0 = 0.5 * r;
    let s0 = r0 * r0;
    // (a branch the export records: ctp_autodiff::trace::select_less)
    ctp_autodiff::trace::select_less(
        s,
        S::from(s0),
        || {
            let ds = s - s0;
            ds * (0.5 / r0) - ds * ds * (0.125 / (s0 * r0)) + (r0 - r)
        },
        || s.sqrt() - r,
    )
}

/// A hemispherical threat (eq 4): `|rho - c| >= R`. One term per threat,
/// so that the NLP keeps a threat only near the trajectory (screening).
#[derive(Clone, Debug)]
pub struct Threat {
    /// Term and row name, `threat.{name}`.
    pub name: String,
    /// Centre, m.
    pub center: [f64; 3],
    /// Radius, m.
    pub radius: f64,
}

impl VehicleTerm for Threat {
    type Inputs = Position;
    fn name(&self) -> &str {
        &self.name
    }
    fn kind(&self) -> Kind {
        Kind::Path
    }
    fn rows(&self, _j: usize) -> Vec<Row> {
        vec![Row::at_least(self.name.clone(), 0.0).scale(KM).unit("m")]
    }
    fn eval<S: Scalar>(&self, _j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        let d: [S; 3] = std::array::from_fn(|k| s.pos[k] - self.center[k]);
        out.set(0, clearance(&d, self.radius));
    }
    fn hull_bounds(&self, _j: usize, hull: &[[f64; 3]; 4]) -> Vec<Option<[f64; 2]>> {
        let (near, far) = (
            hull_distance(self.center, hull),
            hull_max_distance(self.center, hull),
        );
        vec![Some([
            clearance(&[near], self.radius),
            clearance(&[far], self.radius),
        ])]
    }
    fn screen_distance(&self, _j: usize, s: &VehicleAt<f64>) -> f64 {
        crate::geometry::dist3(&s.pos, &self.center) - self.radius
    }
}

/// A no-fly zone (eq 5, an infinite vertical cylinder): `|(x, y) - c| >=
/// R`. One term per zone.
#[derive(Clone, Debug)]
pub struct NoFly {
    /// Term and row name, `nofly.{name}`.
    pub name: String,
    /// Centre (x, y), m.
    pub center: [f64; 2],
    /// Radius, m.
    pub radius: f64,
}

impl VehicleTerm for NoFly {
    type Inputs = Position;
    fn name(&self) -> &str {
        &self.name
    }
    fn kind(&self) -> Kind {
        Kind::Path
    }
    fn rows(&self, _j: usize) -> Vec<Row> {
        vec![Row::at_least(self.name.clone(), 0.0).scale(KM).unit("m")]
    }
    fn eval<S: Scalar>(&self, _j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        let d = [s.pos[0] - self.center[0], s.pos[1] - self.center[1]];
        out.set(0, clearance(&d, self.radius));
    }
    fn hull_bounds(&self, _j: usize, hull: &[[f64; 3]; 4]) -> Vec<Option<[f64; 2]>> {
        // the cylinder's distance is the plane's: the hull projected
        let flat: [[f64; 3]; 4] = std::array::from_fn(|i| [hull[i][0], hull[i][1], 0.0]);
        let c = [self.center[0], self.center[1], 0.0];
        let (near, far) = (hull_distance(c, &flat), hull_max_distance(c, &flat));
        vec![Some([
            clearance(&[near], self.radius),
            clearance(&[far], self.radius),
        ])]
    }
    fn screen_distance(&self, _j: usize, s: &VehicleAt<f64>) -> f64 {
        let (dx, dy) = (s.pos[0] - self.center[0], s.pos[1] - self.center[1]);
        (dx * dx + dy * dy).sqrt() - self.radius
    }
}

/// `atan2(cross(a, b), dot(a, b))`: the wrapped angle from b to a, smooth
/// wherever `a` and `b` are nonzero.
pub fn angle_between<S: Scalar>(a: [S; 2], b: [S; 2]) -> S {
    smooth_atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])
}

/// Per-vehicle initial conditions.
#[derive(Clone, Debug)]
struct InitialData {
    ip: [f64; 3],
    speed: f64,
    gamma: f64,
    heading: f64,
    controls: [f64; 3],
}

/// Initial conditions Phi_0 (eq 24) at tau = 0, all `== 0`: position minus
/// IP, speed, flight-path angle, heading (as the angle between the flight
/// direction and the initial heading), n_x, A, B.
#[derive(Clone, Debug)]
pub struct Initial {
    data: Vec<InitialData>,
}

impl Initial {
    /// Row names (after `initial.`).
    pub const ROWS: [&'static str; 9] =
        ["x", "y", "h", "speed", "gamma", "heading", "n_x", "A", "B"];

    /// From the mission's vehicles.
    pub fn new(ms: &Mission) -> Self {
        Self {
            data: ms
                .vehicles
                .iter()
                .map(|v| InitialData {
                    ip: v.ip,
                    speed: v.speed,
                    gamma: v.gamma,
                    heading: v.heading,
                    controls: [v.controls.n_x, v.controls.a, v.controls.b],
                })
                .collect(),
        }
    }
}

impl VehicleTerm for Initial {
    type Inputs = Full;
    fn name(&self) -> &str {
        "initial"
    }
    fn kind(&self) -> Kind {
        Kind::Initial
    }
    fn rows(&self, j: usize) -> Vec<Row> {
        let d = &self.data[j];
        let scale = [KM, KM, KM, SPEED, 1.0, 1.0, 1.0, 1.0, 1.0];
        let unit = ["m", "m", "m", "m/s", "rad", "rad", "g", "g", "g"];
        let target = [
            d.ip[0],
            d.ip[1],
            d.ip[2],
            d.speed,
            d.gamma,
            0.0,
            d.controls[0],
            d.controls[1],
            d.controls[2],
        ];
        (0..9)
            .map(|i| {
                Row::equal_to(format!("initial.{}", Self::ROWS[i]), target[i])
                    .scale(scale[i])
                    .unit(unit[i])
            })
            .collect()
    }
    fn eval<S: Scalar>(&self, j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        let d = &self.data[j];
        let dir0 = [S::from(d.heading.cos()), S::from(d.heading.sin())];
        out.set(0, s.pos[0]);
        out.set(1, s.pos[1]);
        out.set(2, s.pos[2]);
        out.set(3, s.v);
        out.set(4, s.gamma);
        out.set(5, angle_between([s.vel[0], s.vel[1]], dir0));
        out.set(6, s.n_x);
        out.set(7, s.a);
        out.set(8, s.b);
    }
}

/// Terminal conditions (eq 6 and section 2.1) at tau = 1: the release point
/// in the AAR box, release speed and flight-path angle within tolerance,
/// and the flight direction pointing at the target.
#[derive(Clone, Debug)]
pub struct Terminal {
    aar: Vec<[f64; 3]>,
    target: Vec<[f64; 2]>,
    half_widths: [f64; 3],
    speed: f64,
    gamma: f64,
    tol: [f64; 3],
}

impl Terminal {
    /// Row names (after `terminal.`).
    pub const ROWS: [&'static str; 6] = ["x", "y", "h", "speed", "gamma", "heading"];

    /// From the mission.
    pub fn new(ms: &Mission) -> Self {
        let r = &ms.release;
        Self {
            aar: ms.vehicles.iter().map(|v| v.aar_center).collect(),
            target: ms
                .vehicles
                .iter()
                .map(|v| [v.target[0], v.target[1]])
                .collect(),
            half_widths: r.half_widths,
            speed: r.speed,
            gamma: r.gamma,
            tol: [r.tol_speed, r.tol_gamma, r.tol_heading],
        }
    }
}

impl VehicleTerm for Terminal {
    type Inputs = Velocity;
    fn name(&self) -> &str {
        "terminal"
    }
    fn kind(&self) -> Kind {
        Kind::Terminal
    }
    fn rows(&self, j: usize) -> Vec<Row> {
        let c = self.aar[j];
        let hw = self.half_widths;
        let n = |s: &str| format!("terminal.{s}");
        vec![
            Row::between(n("x"), c[0] - hw[0], c[0] + hw[0])
                .scale(KM)
                .unit("m"),
            Row::between(n("y"), c[1] - hw[1], c[1] + hw[1])
                .scale(KM)
                .unit("m"),
            Row::between(n("h"), c[2] - hw[2], c[2] + hw[2])
                .scale(KM)
                .unit("m"),
            Row::between(
                n("speed"),
                self.speed - self.tol[0],
                self.speed + self.tol[0],
            )
            .scale(SPEED)
            .unit("m/s"),
            Row::between(
                n("gamma"),
                self.gamma - self.tol[1],
                self.gamma + self.tol[1],
            )
            .unit("rad"),
            Row::between(n("heading"), -self.tol[2], self.tol[2]).unit("rad"),
        ]
    }
    fn eval<S: Scalar>(&self, j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        let tg = self.target[j];
        let to_target = [-s.pos[0] + tg[0], -s.pos[1] + tg[1]];
        out.set(0, s.pos[0]);
        out.set(1, s.pos[1]);
        out.set(2, s.pos[2]);
        out.set(3, s.v);
        out.set(4, s.gamma);
        out.set(5, angle_between([s.vel[0], s.vel[1]], to_target));
    }
}

/// Time cost `w_t T / Gamma_j` (eq 10).
#[derive(Clone, Debug)]
pub struct TimeCost {
    /// w_t.
    pub weight: f64,
    /// Gamma_j per vehicle, s.
    pub gamma_s: Vec<f64>,
}

impl VehicleTerm for TimeCost {
    type Inputs = Duration;
    fn name(&self) -> &str {
        "J_t"
    }
    fn kind(&self) -> Kind {
        Kind::DurationCost
    }
    fn rows(&self, _j: usize) -> Vec<Row> {
        vec![Row::cost("J_t")]
    }
    fn eval<S: Scalar>(&self, j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        out.set(0, s.duration * (self.weight / self.gamma_s[j]));
    }
}

/// Radar detection cost `w_r int_0^1 PRD dtau` (eq 11 in virtual time).
#[derive(Clone, Debug)]
pub struct RadarCost {
    /// w_r.
    pub weight: f64,
    /// The radars.
    pub radars: Vec<Radar>,
}

impl VehicleTerm for RadarCost {
    type Inputs = Position;
    fn name(&self) -> &str {
        "J_prd"
    }
    fn kind(&self) -> Kind {
        Kind::RunningCost
    }
    fn rows(&self, _j: usize) -> Vec<Row> {
        vec![Row::cost("J_prd")]
    }
    fn eval<S: Scalar>(&self, _j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        out.set(0, prd(&s.pos, &self.radars) * self.weight);
    }
}

/// Damage cost `w_d J_dest = w_d (1 - mean D_s)` at the release state
/// (eq 12).
#[derive(Clone, Debug)]
pub struct DamageCost {
    /// w_d.
    pub weight: f64,
    /// Gravity.
    pub g: f64,
    /// Weapon model per vehicle (its target).
    pub weapons: Vec<Weapon>,
}

impl VehicleTerm for DamageCost {
    type Inputs = Velocity;
    fn name(&self) -> &str {
        "J_dest"
    }
    fn kind(&self) -> Kind {
        Kind::TerminalCost
    }
    fn rows(&self, _j: usize) -> Vec<Row> {
        vec![Row::cost("J_dest")]
    }
    fn eval<S: Scalar>(&self, j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        let rel = [s.pos[0], s.pos[1], s.pos[2], s.v, s.gamma, s.psi];
        let d = damage_probability(rel, &self.weapons[j], self.g);
        out.set(0, (-d + 1.0) * self.weight);
    }
}

/// Collision avoidance (eq 7) at common true times:
/// `|rho_j(t) - rho_k(t)| >= d_safe` through `clearance`.
#[derive(Clone, Debug)]
pub struct Separation {
    /// d_safe, m.
    pub d_safe: f64,
}

impl PairTerm for Separation {
    fn name(&self) -> &str {
        "separation"
    }
    fn rows(&self, _j: usize, _k: usize) -> Vec<Row> {
        vec![Row::at_least("separation", 0.0).scale(KM).unit("m")]
    }
    fn reach(&self) -> f64 {
        self.d_safe
    }
    fn eval<S: Scalar>(&self, a: &VehicleAt<S>, b: &VehicleAt<S>, out: &mut Out<'_, S>) {
        let d: [S; 3] = std::array::from_fn(|c| a.pos[c] - b.pos[c]);
        out.set(0, clearance(&d, self.d_safe));
    }
    fn hull_bounds(&self, hull: &[[f64; 3]; 4], slack: f64) -> Vec<Option<[f64; 2]>> {
        let o = [0.0; 3];
        let near = (hull_distance(o, hull) - slack).max(0.0);
        let far = hull_max_distance(o, hull) + slack;
        vec![Some([
            clearance(&[near], self.d_safe),
            clearance(&[far], self.d_safe),
        ])]
    }
}

/// Timing (eq 8): `T_b - T_a` for the constrained pairs (simultaneous:
/// `= 0` against the first vehicle; sequence: consecutive vehicles of the
/// order, `= interval` when tight, `>= interval` otherwise).
#[derive(Clone, Debug)]
pub struct TimingRows {
    blocks: Vec<([usize; 2], Vec<Row>)>,
}

impl TimingRows {
    /// From the mission.
    pub fn new(ms: &Mission) -> Self {
        let pairs: Vec<(usize, usize)> = match &ms.timing {
            Timing::Simultaneous => (1..ms.vehicles.len()).map(|j| (0, j)).collect(),
            Timing::Sequence { order, .. } => order.windows(2).map(|w| (w[0], w[1])).collect(),
        };
        let blocks = pairs
            .into_iter()
            .map(|(a, c)| {
                let nm = format!("timing[{},{}]", ms.vehicles[a].name, ms.vehicles[c].name);
                let row = match &ms.timing {
                    Timing::Simultaneous => Row::equal_to(nm, 0.0).scale(TIME).unit("s"),
                    Timing::Sequence {
                        interval,
                        tight: true,
                        ..
                    } => Row::equal_to(nm, *interval).scale(TIME).unit("s"),
                    Timing::Sequence {
                        interval,
                        tight: false,
                        ..
                    } => Row::at_least(nm, *interval).scale(TIME).unit("s"),
                };
                ([a, c], vec![row])
            })
            .collect();
        Self { blocks }
    }
}

impl DurationsTerm for TimingRows {
    fn name(&self) -> &str {
        "timing"
    }
    fn blocks(&self) -> Vec<([usize; 2], Vec<Row>)> {
        self.blocks.clone()
    }
    fn eval<S: Scalar>(&self, _block: usize, t: [S; 2], out: &mut Out<'_, S>) {
        out.set(0, t[1] - t[0]);
    }
    fn linear(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::clearance;
    use num_dual::{second_derivative, Dual2_64};

    /// The row along the ray `d = t u` (`|u| = 1`) with its first and
    /// second derivatives in `t`.
    fn along(t: f64, u: [f64; 3], r: f64) -> (f64, f64, f64) {
        second_derivative(
            |t: Dual2_64| {
                let d: [Dual2_64; 3] = std::array::from_fn(|c| t * u[c]);
                clearance(&d, r)
            },
            t,
        )
    }

    #[test]
    fn clearance_is_the_distance_outside_half_the_radius_and_c2_inside() {
        let r = 2000.0;
        let n = (1.0f64 + 4.0 + 9.0).sqrt();
        let u = [1.0 / n, -2.0 / n, 3.0 / n];
        // outside R/2: exactly |d| - R, no curvature along d
        for &t in &[1000.0, 1500.0, 2000.0, 2500.0, 1e5] {
            let (v, d1, d2) = along(t, u, r);
            assert!((v - (t - r)).abs() <= 1e-12 * t, "value at {t}: {v}");
            assert!(
                (d1 - 1.0).abs() < 1e-12 && d2.abs() < 1e-15,
                "{t}: {d1} {d2}"
            );
        }
        // the switch at R/2 is C^2: value, slope and curvature agree from both sides
        let (t0, h) = (1000.0, 1e-6);
        let (a, b) = (along(t0 - h, u, r), along(t0 + h, u, r));
        assert!(
            (a.0 - b.0).abs() < 3.0 * h && (a.1 - b.1).abs() < 1e-8,
            "{a:?} {b:?}"
        );
        assert!((a.2 - b.2).abs() < 1e-8, "curvature {a:?} {b:?}");
        // inside: increasing in |d|, finite with finite derivatives at d = 0
        let mut last = f64::NEG_INFINITY;
        for i in 0..=100 {
            let (v, d1, d2) = along(10.0 * i as f64, u, r);
            assert!(v.is_finite() && d1.is_finite() && d2.is_finite());
            assert!(v > last && d1 >= 0.0, "not increasing at {}", 10 * i);
            last = v;
        }
        let (v0, d10, _) = along(0.0, u, r);
        assert!((v0 - (0.375 * 0.5 * r - r)).abs() < 1e-9 && d10 == 0.0);
    }
}
