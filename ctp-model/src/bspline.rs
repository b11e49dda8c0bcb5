//! Clamped cubic B-splines (the flat outputs, eq 19 and MODEL.md).
//!
//! The problems use uniform knots `[0,0,0,0, 1/(m-3), ..., (m-4)/(m-3),
//! 1,1,1,1]` for `m` control points ([`Knots::new`]) unless a vehicle is
//! given its own (a re-plan solves on its parent's exact remainder's);
//! solution files may carry any clamped cubic knot vector
//! ([`Knots::from_vec`], e.g. after an exact knot insertion,
//! [`Spline::insert_knot`] and [`Spline::with_control_points`], Boehm
//! 1980), which evaluates the same way. Everything is generic over the scalar so that the spline can be
//! evaluated — and differentiated — at a virtual time `tau` that is itself a
//! dual number (collision terms at common true times).

use ctp_autodiff::Scalar;

/// Spline degree (only cubic is implemented).
pub const DEGREE: usize = 3;

/// A clamped cubic knot layout with `m` control points: uniform
/// ([`Knots::new`]) or general ([`Knots::from_vec`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Knots {
    m: usize,
    knots: Vec<f64>,
    /// `true` for [`Knots::new`]'s uniform layout (spans found by a
    /// division instead of a search).
    uniform: bool,
}

impl Knots {
    /// Knot vector for `m >= 4` control points.
    ///
    /// # Panics
    /// If `m < 4` (scenario validation rejects that earlier).
    pub fn new(m: usize) -> Self {
        assert!(
            m > DEGREE,
            "a cubic B-spline needs at least 4 control points, got {m}"
        );
        let spans = m - DEGREE;
        let mut knots = vec![0.0; DEGREE + 1];
        for j in 1..spans {
            knots.push(j as f64 / spans as f64);
        }
        knots.extend([1.0; DEGREE + 1]);
        debug_assert_eq!(knots.len(), m + DEGREE + 1);
        Self {
            m,
            knots,
            uniform: true,
        }
    }

    /// A general clamped cubic knot vector on `[0, 1]`: at least 8 finite,
    /// nondecreasing knots, the first 4 equal to 0 and the last 4 equal to
    /// 1, interior knots strictly inside `(0, 1)` and repeated at most 3
    /// times. The error names the first knot that breaks a rule.
    pub fn from_vec(knots: Vec<f64>) -> Result<Self, String> {
        let n = knots.len();
        if n < 2 * (DEGREE + 1) {
            return Err(format!(
                "{n} knots, a clamped cubic B-spline needs at least {}",
                2 * (DEGREE + 1)
            ));
        }
        for (i, &k) in knots.iter().enumerate() {
            if !k.is_finite() {
                return Err(format!("knot {i} = {k} is not finite"));
            }
            if i > 0 && k < knots[i - 1] {
                return Err(format!(
                    "knot {i} = {k} is less than the previous knot {}",
                    knots[i - 1]
                ));
            }
        }
        for i in 0..=DEGREE {
            if knots[i] != 0.0 || knots[n - 1 - i] != 1.0 {
                return Err(format!(
                    "not clamped on [0, 1]: the first {0} knots must be 0 and the last {0} must be 1",
                    DEGREE + 1
                ));
            }
        }
        let interior = &knots[DEGREE + 1..n - DEGREE - 1];
        if let Some(k) = interior.iter().find(|&&k| k <= 0.0 || k >= 1.0) {
            return Err(format!("interior knot {k} must lie strictly inside (0, 1)"));
        }
        if let Some(w) = interior.windows(DEGREE + 1).find(|w| w[0] == w[DEGREE]) {
            return Err(format!(
                "interior knot {} is repeated more than {DEGREE} times (the spline would be discontinuous)",
                w[0]
            ));
        }
        let m = n - DEGREE - 1;
        let uniform = knots == Knots::new(m).knots;
        Ok(Self { m, knots, uniform })
    }

    /// `true` for the uniform layout of [`Knots::new`].
    pub fn is_uniform(&self) -> bool {
        self.uniform
    }

    /// Number of control points.
    pub fn num_control_points(&self) -> usize {
        self.m
    }

    /// Number of non-empty knot spans (`m - 3`).
    pub fn num_spans(&self) -> usize {
        self.m - DEGREE
    }

    /// The knot vector.
    pub fn as_slice(&self) -> &[f64] {
        &self.knots
    }

    /// Index of the first of the four control points that are nonzero on
    /// the span containing `tau` (clamped to `[0, 1]`; `tau = 1` belongs to
    /// the last span). For uniform knots this equals the span number
    /// `0..m-3`; for general knots it is the `k` with
    /// `knots[k+3] <= tau < knots[k+4]` (a non-empty span).
    pub fn span(&self, tau: f64) -> usize {
        let s = self.num_spans();
        if tau.is_nan() || tau <= 0.0 {
            return 0;
        }
        if self.uniform {
            return ((tau * s as f64).floor() as usize).min(s - 1);
        }
        // knots[3..m] are the left ends of spans 0..m-3; the last one whose
        // left end is <= tau (tau >= 1 falls in the last span)
        let left = &self.knots[DEGREE..self.m];
        (left.partition_point(|&u| u <= tau) - 1).min(s - 1)
    }

    /// Values and first and second derivatives (w.r.t. `tau`) of the four
    /// basis functions `N_{k..k+3}` that live on span `k`, evaluated at `tau`
    /// with the polynomial of span `k` (outside the span this extrapolates the
    /// same cubic piece smoothly). Piegl & Tiller, algorithm A2.3.
    pub fn basis<S: Scalar>(&self, k: usize, tau: S) -> [[S; 4]; 3] {
        const P: usize = DEGREE;
        let i = k + P; // knot-span index: U[i] <= tau < U[i+1]
        let u = &self.knots;
        let zero = S::from(0.0);
        let mut ndu = [[zero; P + 1]; P + 1];
        let mut left = [zero; P + 1];
        let mut right = [zero; P + 1];
        ndu[0][0] = S::from(1.0);
        for j in 1..=P {
            left[j] = tau - u[i + 1 - j];
            right[j] = S::from(u[i + j]) - tau;
            let mut saved = zero;
            for r in 0..j {
                // knot difference: a constant, computed exactly
                ndu[j][r] = S::from(u[i + r + 1] - u[i + 1 + r - j]);
                let temp = ndu[r][j - 1] / ndu[j][r];
                ndu[r][j] = saved + right[r + 1] * temp;
                saved = left[j - r] * temp;
            }
            ndu[j][j] = saved;
        }
        let mut ders = [[zero; P + 1]; 3];
        for j in 0..=P {
            ders[0][j] = ndu[j][P];
        }
        let mut a = [[zero; P + 1]; 2];
        for r in 0..=P as isize {
            let (mut s1, mut s2) = (0usize, 1usize);
            a[0][0] = S::from(1.0);
            for kk in 1..=2isize {
                let mut d = zero;
                let rk = r - kk;
                let pk = P as isize - kk;
                if r >= kk {
                    a[s2][0] = a[s1][0] / ndu[(pk + 1) as usize][rk as usize];
                    d = a[s2][0] * ndu[rk as usize][pk as usize];
                }
                let j1 = if rk >= -1 { 1 } else { -rk };
                let j2 = if r - 1 <= pk { kk - 1 } else { P as isize - r };
                for j in j1..=j2 {
                    let (ju, rkj) = (j as usize, (rk + j) as usize);
                    a[s2][ju] = (a[s1][ju] - a[s1][ju - 1]) / ndu[(pk + 1) as usize][rkj];
                    d += a[s2][ju] * ndu[rkj][pk as usize];
                }
                if r <= pk {
                    let ku = kk as usize;
                    a[s2][ku] = -a[s1][ku - 1] / ndu[(pk + 1) as usize][r as usize];
                    d += a[s2][ku] * ndu[r as usize][pk as usize];
                }
                ders[kk as usize][r as usize] = d;
                std::mem::swap(&mut s1, &mut s2);
            }
        }
        let mut f = P as f64;
        for (kk, row) in ders.iter_mut().enumerate().skip(1) {
            for v in row.iter_mut() {
                *v *= f;
            }
            f *= (P - kk) as f64;
        }
        ders
    }

    /// Values only of the four basis functions on span `k` at `tau`
    /// (Cox-de Boor, Piegl & Tiller A2.2): cheaper than [`Knots::basis`]
    /// when no derivative in tau is needed.
    pub fn basis_values<S: Scalar>(&self, k: usize, tau: S) -> [S; 4] {
        const P: usize = DEGREE;
        let i = k + P;
        let u = &self.knots;
        let zero = S::from(0.0);
        let mut n = [zero; P + 1];
        let mut left = [zero; P + 1];
        let mut right = [zero; P + 1];
        n[0] = S::from(1.0);
        for j in 1..=P {
            left[j] = tau - u[i + 1 - j];
            right[j] = S::from(u[i + j]) - tau;
            let mut saved = zero;
            for r in 0..j {
                let temp = n[r] / (u[i + r + 1] - u[i + 1 + r - j]);
                n[r] = saved + right[r + 1] * temp;
                saved = left[j - r] * temp;
            }
            n[j] = saved;
        }
        n
    }

    /// Basis at a fixed `tau`, in plain numbers: what a collocation term
    /// stores at build time.
    pub fn basis_at(&self, tau: f64) -> BasisAt {
        let k = self.span(tau);
        BasisAt {
            first: k,
            n: self.basis(k, tau.clamp(0.0, 1.0)),
        }
    }
}

/// The four nonzero basis functions (and derivatives) at a fixed `tau`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BasisAt {
    /// Index of the first of the four control points.
    pub first: usize,
    /// `n[d][i]`: d-th derivative of basis `first + i`.
    pub n: [[f64; 4]; 3],
}

/// Position, first and second `tau`-derivatives of a spline point.
#[derive(Clone, Copy, Debug)]
pub struct SplinePoint<S> {
    /// rho(tau).
    pub p: [S; 3],
    /// rho'(tau).
    pub d1: [S; 3],
    /// rho''(tau).
    pub d2: [S; 3],
}

/// Combine four control points `cps[i] = P_{first+i}` with basis values.
pub fn combine<S, B: Copy>(cps: &[[S; 3]; 4], n: &[[B; 4]; 3]) -> SplinePoint<S>
where
    S: Scalar + std::ops::Mul<B, Output = S>,
{
    let zero = S::from(0.0);
    let mut out = SplinePoint {
        p: [zero; 3],
        d1: [zero; 3],
        d2: [zero; 3],
    };
    for (i, cp) in cps.iter().enumerate() {
        for (c, &v) in cp.iter().enumerate() {
            out.p[c] += v * n[0][i];
            out.d1[c] += v * n[1][i];
            out.d2[c] += v * n[2][i];
        }
    }
    out
}

/// A whole spline with plain control points (for checking, plotting and
/// sampling solutions).
#[derive(Clone, Debug, PartialEq)]
pub struct Spline {
    /// Knot layout.
    pub knots: Knots,
    /// Control points in metres.
    pub control_points: Vec<[f64; 3]>,
}

impl Spline {
    /// A spline from control points (at least 4) on uniform knots.
    pub fn new(control_points: Vec<[f64; 3]>) -> Self {
        Self {
            knots: Knots::new(control_points.len()),
            control_points,
        }
    }

    /// A spline on a general clamped cubic knot vector ([`Knots::from_vec`]);
    /// `knots.len()` must be `control_points.len() + 4`.
    pub fn with_knots(knots: Vec<f64>, control_points: Vec<[f64; 3]>) -> Result<Self, String> {
        let knots = Knots::from_vec(knots)?;
        if knots.num_control_points() != control_points.len() {
            return Err(format!(
                "{} knots need {} control points, got {}",
                knots.as_slice().len(),
                knots.num_control_points(),
                control_points.len()
            ));
        }
        Ok(Self {
            knots,
            control_points,
        })
    }

    /// The same curve with the knot `u` (strictly inside `(0, 1)`) inserted
    /// once (Boehm's algorithm): one more control point, identical
    /// positions and derivatives everywhere.
    pub fn insert_knot(&self, u: f64) -> Result<Self, String> {
        if !(u > 0.0 && u < 1.0) {
            return Err(format!("knot {u} must lie strictly inside (0, 1)"));
        }
        let t = self.knots.as_slice();
        let k = self.knots.span(u) + DEGREE; // t[k] <= u < t[k+1]
        let p = &self.control_points;
        let mut q = Vec::with_capacity(p.len() + 1);
        for i in 0..=p.len() {
            if i + DEGREE <= k {
                q.push(p[i]);
            } else if i > k {
                q.push(p[i - 1]);
            } else {
                let a = (u - t[i]) / (t[i + DEGREE] - t[i]);
                q.push(std::array::from_fn(|c| {
                    (1.0 - a) * p[i - 1][c] + a * p[i][c]
                }));
            }
        }
        let mut knots = t.to_vec();
        knots.insert(k + 1, u);
        Self::with_knots(knots, q)
    }

    /// Evaluate at `tau in [0, 1]` (clamped).
    pub fn eval(&self, tau: f64) -> SplinePoint<f64> {
        let b = self.knots.basis_at(tau);
        let cps: [[f64; 3]; 4] = std::array::from_fn(|i| self.control_points[b.first + i]);
        combine(&cps, &b.n)
    }

    /// The same curve on `m` control points by exact knot insertions
    /// ([`Spline::insert_knot`]): the `i`-th of `n` at the middle of the
    /// longest span, of equally long ones (within 1e-12) the one whose
    /// middle is nearest to `(i + 1/2) / n`, so that the new knots spread
    /// over `[0, 1]`; `m` below the spline's count is an error.
    pub fn with_control_points(&self, m: usize) -> Result<Self, String> {
        let have = self.control_points.len();
        if m < have {
            return Err(format!(
                "{have} control points cannot become {m} by knot insertion"
            ));
        }
        let n = m - have;
        let mut s = self.clone();
        for i in 0..n {
            let target = (i as f64 + 0.5) / n as f64;
            let u = s.knots.as_slice();
            let spans = DEGREE..u.len() - DEGREE - 1;
            let longest = spans.clone().map(|k| u[k + 1] - u[k]).fold(0.0, f64::max);
            let k = spans
                .filter(|&k| u[k + 1] - u[k] >= longest - 1e-12)
                .min_by(|&a, &b| {
                    let d = |k: usize| (0.5 * (u[k] + u[k + 1]) - target).abs();
                    d(a).total_cmp(&d(b))
                })
                .expect("a clamped spline has a non-empty span");
            s = s.insert_knot(0.5 * (u[k] + u[k + 1]))?;
        }
        Ok(s)
    }

    /// The position alone at `tau in [0, 1]` (clamped): `eval(tau).p` bit
    /// for bit (the same basis values, summed in the same order), without
    /// the derivatives.
    pub fn position(&self, tau: f64) -> [f64; 3] {
        let k = self.knots.span(tau);
        let n = self.knots.basis_values(k, tau.clamp(0.0, 1.0));
        let mut p = [0.0; 3];
        for (i, &w) in n.iter().enumerate() {
            for (pc, &v) in p.iter_mut().zip(&self.control_points[k + i]) {
                *pc += v * w;
            }
        }
        p
    }

    /// Control points of the cubic that interpolates the straight line from
    /// `a` to `b` with uniform speed in tau: Greville abscissae make a
    /// B-spline reproduce linear functions exactly.
    pub fn straight_line(a: [f64; 3], b: [f64; 3], m: usize) -> Self {
        Self::straight_line_on(Knots::new(m), a, b)
    }

    /// [`Spline::straight_line`] on the knots `knots`.
    pub fn straight_line_on(knots: Knots, a: [f64; 3], b: [f64; 3]) -> Self {
        let m = knots.num_control_points();
        let u = knots.as_slice();
        let cps = (0..m)
            .map(|i| {
                let g = (u[i + 1] + u[i + 2] + u[i + 3]) / 3.0;
                std::array::from_fn(|c| a[c] + g * (b[c] - a[c]))
            })
            .collect();
        Self {
            knots,
            control_points: cps,
        }
    }

    /// Least-squares fit of `m` control points to positions sampled at
    /// `taus` (used to write collocation results in the interchange format).
    pub fn fit(taus: &[f64], points: &[[f64; 3]], m: usize) -> Self {
        Self::fit_on(Knots::new(m), taus, points)
    }

    /// [`Spline::fit`] on the knots `knots`.
    pub fn fit_on(knots: Knots, taus: &[f64], points: &[[f64; 3]]) -> Self {
        let m = knots.num_control_points();
        let mut a = nalgebra::DMatrix::<f64>::zeros(taus.len(), m);
        for (r, &t) in taus.iter().enumerate() {
            let b = knots.basis_at(t);
            for i in 0..4 {
                a[(r, b.first + i)] = b.n[0][i];
            }
        }
        let ata = a.transpose() * &a;
        let chol = nalgebra::Cholesky::new(ata).expect("fit: at least m distinct samples needed");
        let mut cps = vec![[0.0; 3]; m];
        for c in 0..3 {
            let rhs = a.transpose()
                * nalgebra::DVector::from_iterator(taus.len(), points.iter().map(|p| p[c]));
            let sol = chol.solve(&rhs);
            for i in 0..m {
                cps[i][c] = sol[i];
            }
        }
        Self {
            knots,
            control_points: cps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_dual::{first_derivative, Dual64};

    #[test]
    fn partition_of_unity_and_derivatives() {
        let k = Knots::new(20);
        for i in 0..=200 {
            let t = i as f64 / 200.0;
            let b = k.basis_at(t);
            let s: f64 = b.n[0].iter().sum();
            assert!((s - 1.0).abs() < 1e-14, "sum {s} at {t}");
            assert!(b.n[1].iter().sum::<f64>().abs() < 1e-10);
            assert!(b.n[2].iter().sum::<f64>().abs() < 1e-8);
        }
    }

    #[test]
    fn basis_derivatives_match_dual_tau() {
        let k = Knots::new(9);
        for &t in &[0.0, 0.03, 0.2, 0.5, 0.77, 0.99, 1.0] {
            let span = k.span(t);
            for i in 0..4 {
                let (_, d) = first_derivative(|x: Dual64| k.basis(span, x)[0][i], t);
                let exact = k.basis(span, t)[1][i];
                assert!((d - exact).abs() < 1e-10, "N' at {t}: {d} vs {exact}");
                let (_, d2) = first_derivative(|x: Dual64| k.basis(span, x)[1][i], t);
                assert!((d2 - k.basis(span, t)[2][i]).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn basis_values_agree_with_basis() {
        let k = Knots::new(11);
        for i in 0..=40 {
            let t = i as f64 / 40.0;
            let span = k.span(t);
            let a = k.basis_values(span, t);
            let b = k.basis(span, t)[0];
            for q in 0..4 {
                assert!((a[q] - b[q]).abs() < 1e-14);
            }
        }
    }

    #[test]
    fn the_position_alone_is_the_evaluated_position_bit_for_bit() {
        let line = Spline::straight_line([100.0, -30.0, 1000.0], [3000.0, 4000.0, 2000.0], 12);
        let cps = line
            .control_points
            .iter()
            .enumerate()
            .map(|(i, p)| {
                [
                    p[0] + 37.0 * (i as f64).sin(),
                    p[1] * 1.1,
                    p[2] - 13.0 * i as f64,
                ]
            })
            .collect();
        let wavy = Spline::with_knots(line.knots.as_slice().to_vec(), cps).unwrap();
        // non-uniform knots too
        let refined = wavy.insert_knot(0.4137).unwrap();
        for s in [&line, &wavy, &refined] {
            for i in -3..=1003 {
                let t = i as f64 / 1000.0 + 1e-7 * (i % 3) as f64;
                let (a, b) = (s.position(t), s.eval(t).p);
                assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "tau {t}");
            }
        }
    }

    #[test]
    fn clamped_ends_and_straight_line() {
        let s = Spline::straight_line([0.0, 0.0, 1000.0], [3000.0, 4000.0, 2000.0], 12);
        let p0 = s.eval(0.0);
        let p1 = s.eval(1.0);
        assert_eq!(p0.p, [0.0, 0.0, 1000.0]);
        for c in 0..3 {
            assert!((p1.p[c] - [3000.0, 4000.0, 2000.0][c]).abs() < 1e-9);
        }
        for i in 0..=50 {
            let t = i as f64 / 50.0;
            let q = s.eval(t);
            assert!((q.p[0] - 3000.0 * t).abs() < 1e-8);
            assert!((q.d1[1] - 4000.0).abs() < 1e-8, "uniform speed");
            assert!(q.d2[2].abs() < 1e-7);
        }
    }

    #[test]
    fn general_knots_validate_and_evaluate() {
        let cps: Vec<[f64; 3]> = (0..9)
            .map(|i| [i as f64 * 100.0, (i * i) as f64, (i as f64).cos()])
            .collect();
        let s = Spline::new(cps.clone());
        // the uniform vector through from_vec is recognised and equal
        let u = Knots::from_vec(s.knots.as_slice().to_vec()).unwrap();
        assert!(u.is_uniform());
        assert_eq!(u, s.knots);
        // exact knot insertions (also a repeated and an existing knot)
        let mut r = s.clone();
        for &k in &[0.37, 0.37, 0.5, 0.9, 1.0 / 6.0, 0.001] {
            r = r.insert_knot(k).unwrap();
            assert!(!r.knots.is_uniform());
        }
        assert_eq!(r.control_points.len(), cps.len() + 6);
        for i in 0..=400 {
            let t = i as f64 / 400.0;
            let (a, b) = (s.eval(t), r.eval(t));
            for c in 0..3 {
                assert!((a.p[c] - b.p[c]).abs() < 1e-9, "p at {t}");
                assert!((a.d1[c] - b.d1[c]).abs() < 1e-7, "d1 at {t}");
                assert!((a.d2[c] - b.d2[c]).abs() < 1e-5, "d2 at {t}");
            }
        }
        // spans of a general vector: knots[k+3] <= tau < knots[k+4]
        let k = Knots::from_vec(vec![0., 0., 0., 0., 0.2, 0.2, 0.7, 1., 1., 1., 1.]).unwrap();
        assert_eq!(k.num_control_points(), 7);
        assert_eq!(k.span(0.0), 0);
        assert_eq!(k.span(0.1), 0);
        assert_eq!(k.span(0.2), 2);
        assert_eq!(k.span(0.69), 2);
        assert_eq!(k.span(0.7), 3);
        assert_eq!(k.span(1.0), 3);
        assert_eq!(k.span(7.0), 3);
        assert_eq!(k.span(f64::NAN), 0);
        for bad in [
            vec![0., 0., 0., 1., 1., 1., 1.],
            vec![0., 0., 0., 0.1, 0.5, 1., 1., 1., 1.],
            vec![0., 0., 0., 0., 0.5, 0.4, 1., 1., 1., 1.],
            vec![0., 0., 0., 0., 0.5, 0.5, 0.5, 0.5, 1., 1., 1., 1.],
            vec![0., 0., 0., 0., 0., 1., 1., 1., 1.],
            vec![0., 0., 0., 0., f64::NAN, 1., 1., 1., 1.],
        ] {
            assert!(Knots::from_vec(bad.clone()).is_err(), "{bad:?}");
        }
        assert!(Spline::with_knots(k.as_slice().to_vec(), cps).is_err());
    }

    #[test]
    fn knot_insertions_to_a_count_keep_the_curve_and_spread_the_knots() {
        let cps: Vec<[f64; 3]> = (0..8)
            .map(|i| {
                [
                    i as f64 * 1000.0,
                    (i * i) as f64 * 30.0,
                    (i as f64).cos() * 50.0,
                ]
            })
            .collect();
        let s = Spline::new(cps);
        let r = s.with_control_points(13).unwrap();
        assert_eq!(r.control_points.len(), 13);
        // relative to each vector's size
        let rel = |a: [f64; 3], b: [f64; 3]| {
            let n = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
            n(std::array::from_fn(|c| a[c] - b[c])) / n(a).max(1.0)
        };
        for i in 0..=500 {
            let t = i as f64 / 500.0;
            let (a, b) = (s.eval(t), r.eval(t));
            assert!(rel(a.p, b.p) < 1e-13, "p at {t}");
            assert!(rel(a.d1, b.d1) < 1e-12, "d1 at {t}");
            assert!(rel(a.d2, b.d2) < 1e-11, "d2 at {t}");
        }
        // five equal spans, five insertions: one in each
        let u = r.knots.as_slice();
        let interior: Vec<f64> = u[4..u.len() - 4].to_vec();
        let want = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9];
        for (a, b) in interior.iter().zip(want) {
            assert!((a - b).abs() < 1e-15, "{interior:?}");
        }
        assert_eq!(s.with_control_points(8).unwrap(), s);
        assert!(s.with_control_points(7).is_err());
    }

    #[test]
    fn fit_reproduces_a_spline() {
        let cps: Vec<[f64; 3]> = (0..10)
            .map(|i| [i as f64 * 100.0, (i * i) as f64, (i as f64).sin()])
            .collect();
        let s = Spline::new(cps.clone());
        let taus: Vec<f64> = (0..=80).map(|i| i as f64 / 80.0).collect();
        let pts: Vec<[f64; 3]> = taus.iter().map(|&t| s.eval(t).p).collect();
        let f = Spline::fit(&taus, &pts, 10);
        for (a, b) in f.control_points.iter().zip(&cps) {
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() < 1e-8);
            }
        }
    }
}
