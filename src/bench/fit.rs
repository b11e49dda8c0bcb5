//! The derived numbers of `ctp bench`: power-law fits of the scaling
//! cases (least squares on logs) and ratios against the CasADi peer.

use super::report::{CaseRecord, EvalRow, PeerRow, RatioRow, SolveRow};
use serde::{Deserialize, Serialize};

/// A least-squares power law `y ~ N_c^a N_v^b`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PowerFit {
    /// What was fitted.
    pub quantity: String,
    /// Exponent of N_c (None if N_c did not vary).
    pub exponent_nc: Option<f64>,
    /// Exponent of N_v (None if N_v did not vary).
    pub exponent_nv: Option<f64>,
    /// Coefficient of determination on logs.
    pub r2: f64,
    /// Points used.
    pub points: usize,
}

/// Fit `ln y = c + a ln n_c + b ln n_v` by least squares over the points
/// `(n_c, n_v, y)` with finite positive values. A regressor that does not
/// vary is left out (its exponent is `None`). `None` with fewer than 2
/// usable points.
pub fn fit_power_law(quantity: &str, pts: &[(f64, f64, f64)]) -> Option<PowerFit> {
    let data: Vec<[f64; 3]> = pts
        .iter()
        .filter(|p| [p.0, p.1, p.2].iter().all(|v| v.is_finite() && *v > 0.0))
        .map(|p| [p.0.ln(), p.1.ln(), p.2.ln()])
        .collect();
    let n = data.len();
    if n < 2 {
        return None;
    }
    let mean = |k: usize| data.iter().map(|d| d[k]).sum::<f64>() / n as f64;
    let (m0, m1, my) = (mean(0), mean(1), mean(2));
    let c = |a: usize, ma: f64, b: usize, mb: f64| {
        data.iter().map(|d| (d[a] - ma) * (d[b] - mb)).sum::<f64>()
    };
    let (s00, s11, s01) = (c(0, m0, 0, m0), c(1, m1, 1, m1), c(0, m0, 1, m1));
    let (s0y, s1y, syy) = (c(0, m0, 2, my), c(1, m1, 2, my), c(2, my, 2, my));
    let eps = 1e-12;
    let (a, b) = match (s00 > eps, s11 > eps) {
        (true, true) => {
            let det = s00 * s11 - s01 * s01;
            if det.abs() <= eps * s00 * s11 {
                return None;
            }
            (
                Some((s0y * s11 - s1y * s01) / det),
                Some((s1y * s00 - s0y * s01) / det),
            )
        }
        (true, false) => (Some(s0y / s00), None),
        (false, true) => (None, Some(s1y / s11)),
        (false, false) => return None,
    };
    let explained = a.map_or(0.0, |a| a * s0y) + b.map_or(0.0, |b| b * s1y);
    let r2 = if syy > 0.0 { explained / syy } else { 1.0 };
    Some(PowerFit {
        quantity: quantity.to_string(),
        exponent_nc: a,
        exponent_nv: b,
        r2,
        points: n,
    })
}

/// The fits of a set of cases (only cases with iterations for times).
pub fn scaling_fits(cases: &[CaseRecord]) -> Vec<PowerFit> {
    let pts = |f: &dyn Fn(&CaseRecord) -> f64| -> Vec<(f64, f64, f64)> {
        cases
            .iter()
            .filter(|c| c.iterations > 0)
            .map(|c| (c.collocation as f64, c.vehicles as f64, f(c)))
            .collect()
    };
    type Quantity<'a> = (&'a str, &'a dyn Fn(&CaseRecord) -> f64);
    let quantities: [Quantity; 5] = [
        ("time per iteration", &|c| c.per_iteration_s()),
        ("total solve time", &|c| c.solve_s),
        ("Jacobian nonzeros", &|c| c.sizes[2] as f64),
        ("Hessian nonzeros", &|c| c.sizes[3] as f64),
        ("peak RSS", &|c| c.peak_rss_kb as f64),
    ];
    quantities
        .iter()
        .filter_map(|(name, f)| fit_power_law(name, &pts(*f)))
        .collect()
}

/// Ratios of every single-regime ctp solve against the peer run of the
/// same scenario.
pub fn peer_ratios(solves: &[SolveRow], peers: &[PeerRow], build: &[EvalRow]) -> Vec<RatioRow> {
    let mut out = Vec::new();
    for s in solves.iter().filter(|s| s.regime == "single") {
        let Some(p) = peers.iter().find(|p| p.scenario == s.scenario) else {
            continue;
        };
        let ctp_build = build
            .iter()
            .find(|e| e.scenario == s.scenario)
            .map_or(0.0, |e| e.build_s);
        out.push(RatioRow {
            scenario: s.scenario.clone(),
            solver: s.solver.clone(),
            solve_ratio: s.backend_s / p.solve_s,
            total_ratio: (ctp_build + s.backend_s) / (p.build_s + p.solve_s),
            objective_rel_diff: (s.objective - p.objective).abs() / p.objective.abs().max(1e-12),
            objective_no_worse: s.objective <= p.objective + 1e-9 * p.objective.abs().max(1e-12),
            eval_ratio: s.eval_s / p.eval_s,
            converged: s.status.is_success(),
        });
    }
    out
}

/// Per scenario, the fastest ctp backend against the peer: the fastest
/// converged one, else the fastest.
pub fn fastest_ratios(ratios: &[RatioRow]) -> Vec<&RatioRow> {
    let mut names: Vec<&str> = Vec::new();
    for r in ratios {
        if !names.contains(&r.scenario.as_str()) {
            names.push(&r.scenario);
        }
    }
    names
        .iter()
        .filter_map(|n| {
            let of: Vec<&RatioRow> = ratios.iter().filter(|r| r.scenario == *n).collect();
            let pick = |conv: bool| {
                of.iter()
                    .copied()
                    .filter(|r| !conv || r.converged)
                    .min_by(|a, b| a.solve_ratio.total_cmp(&b.solve_ratio))
            };
            pick(true).or_else(|| pick(false))
        })
        .collect()
}
