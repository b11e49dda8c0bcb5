//! First-order optimality of a solution file, for `ctp check`: the
//! stationarity residual of the final NLP at the file's trajectories with
//! the file's multipliers.
//!
//! The final NLP is rebuilt as the pipeline built it: Problem 4 of the
//! scenario and its terms on the file's last collocation grid
//! (`multipliers.collocation_intervals`), each vehicle on the file's knot
//! vector, with the refinement points the
//! file records (`refinement`) and every pairwise and obstacle row (no
//! screening: a row the solve left out carries no multiplier, so the
//! superset has the same Lagrangian). At the file's point x it evaluates
//! `r = grad f + J' lambda` with the file's row multipliers by name. The
//! bound multipliers, which the file does not carry, are chosen per
//! variable as the KKT test allows best: where a bound of the sign r needs
//! is finite, `z_j = -r_j` cancels r_j and counts in complementarity as
//! `|r_j|` times the distance to that bound (so an interior-point solver's
//! small barrier multipliers are not held against it), else `z_j = 0`. The
//! measure is the SQP's convergence test (Ipopt's scaling, Waechter and
//! Biegler 2006, eq. 5): the larger of the stationarity residual and the
//! complementarity (rows: multiplier times the distance to the bound its
//! sign says, in full for a wrong sign), over `s_d = max(100, (||lambda||_1
//! + ||z||_1) / (m + n)) / 100`, against the default optimality tolerance.

use crate::pipeline::{problem4, Multipliers, SolveOptions};
use ctp_autodiff::Nlp;
use ctp_model::declare::TermSet;
use ctp_model::problems::{PairPoint, Problem4};
use ctp_model::scenario::Scenario;
use ctp_model::solution::SolutionFile;
use ctp_model::Trajectory;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// The refinement points of a final NLP, as a solution file records them
/// (`refinement`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Refinement {
    /// The path rows.
    pub path: Vec<PathRow>,
    /// `(pair term index, first vehicle, second vehicle, t / T_early)`.
    pub pair: Vec<(usize, usize, usize, f64)>,
}

/// A path refinement row as a solution file records it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum PathRow {
    /// `[vehicle, tau, path term index, row index]`: one row of the term.
    Row(usize, f64, usize, usize),
    /// `[vehicle, tau, path term index]`: every row of the term (a file
    /// whose refinement points carry whole terms).
    Term(usize, f64, usize),
}

impl Refinement {
    /// The refinement points of `p4`.
    pub fn of(p4: &Problem4) -> Self {
        Self {
            path: p4
                .extra_points
                .iter()
                .enumerate()
                .flat_map(|(j, pts)| {
                    pts.iter()
                        .map(move |&(tau, k, r)| PathRow::Row(j, tau, k, r))
                })
                .collect(),
            pair: p4
                .extra_pair_points
                .iter()
                .map(|p| (p.term, p.j, p.k, p.frac))
                .collect(),
        }
    }

    /// Add the points to `p4`; an index out of range is an error.
    fn apply(&self, p4: &mut Problem4) -> Result<(), String> {
        let (nv, np, npair) = (
            p4.mission.vehicles.len(),
            p4.terms.vehicle.len(),
            p4.terms.pair.len(),
        );
        for p in &self.path {
            let (j, tau, k, row) = match *p {
                PathRow::Row(j, tau, k, r) => (j, tau, k, Some(r)),
                PathRow::Term(j, tau, k) => (j, tau, k, None),
            };
            if j >= nv || k >= np || !p4.terms.vehicle[k].applies(j) {
                return Err(format!("a refinement point names vehicle {j}, term {k}"));
            }
            let n_rows = p4.terms.vehicle[k].rows(j).len();
            match row {
                Some(r) if r >= n_rows => {
                    return Err(format!(
                        "a refinement point names row {r} of term {k}, which has {n_rows} rows"
                    ))
                }
                Some(r) => p4.add_points(j, &[(tau, k, r)]),
                None => p4.add_points(j, &(0..n_rows).map(|r| (tau, k, r)).collect::<Vec<_>>()),
            };
        }
        for &(term, j, k, frac) in &self.pair {
            if term >= npair || j >= nv || k >= nv {
                return Err(format!(
                    "a pairwise refinement point names term {term}, pair {j}-{k}"
                ));
            }
            p4.add_pair_points(&[PairPoint { term, j, k, frac }]);
        }
        Ok(())
    }
}

/// What `ctp check` says about first-order optimality.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Optimality {
    /// Not checked, and why.
    NotChecked(String),
    /// The scaled stationarity residual, its tolerance and the variable
    /// where it is largest.
    Checked {
        /// `||grad f + J' lambda + z||_inf / s_d`.
        residual: f64,
        /// The default optimality tolerance.
        tolerance: f64,
        /// Variable with the largest residual.
        worst: String,
    },
}

impl Optimality {
    /// `Some(holds)` when checked.
    pub fn holds(&self) -> Option<bool> {
        match self {
            Optimality::NotChecked(_) => None,
            Optimality::Checked {
                residual,
                tolerance,
                ..
            } => Some(*residual <= *tolerance),
        }
    }

    /// For people: `KKT residual r (tolerance t): holds`.
    pub fn line(&self) -> String {
        match self {
            Optimality::NotChecked(why) => format!("not checked: {why}"),
            Optimality::Checked {
                residual,
                tolerance,
                worst,
            } => {
                if *residual <= *tolerance {
                    format!("KKT residual {residual:.3e} (tolerance {tolerance:.0e}): holds")
                } else {
                    format!(
                        "KKT residual {residual:.3e} (tolerance {tolerance:.0e}): does not hold (largest at {worst})"
                    )
                }
            }
        }
    }
}

/// The optimality of `traj` (the trajectories of `sol`) on scenario `sc`,
/// with the multipliers the file carries; `terms` are the terms the file was
/// solved with beyond the scenario's (a re-plan's flown cost, see
/// [`crate::replan_cost`]), empty for a plain solve.
pub fn optimality(
    sc: &Scenario,
    sol: &SolutionFile,
    traj: &[Trajectory],
    terms: &TermSet,
) -> Optimality {
    let not = |s: &str| Optimality::NotChecked(s.to_string());
    let Some(m) = sol.extra.get("multipliers") else {
        return not("the solution file carries no multipliers (first-order conditions need them)");
    };
    let Ok(m) = serde_json::from_value::<Multipliers>(m.clone()) else {
        return not("the file's `multipliers` is not a multiplier record");
    };
    if sol.extra.get("formulation").and_then(|f| f.as_str()) == Some("collocation") {
        return not("the file was solved by the collocation transcription, whose NLP `ctp check` does not rebuild");
    }
    let refinement = match sol.extra.get("refinement") {
        Some(r) => match serde_json::from_value::<Refinement>(r.clone()) {
            Ok(r) => r,
            Err(_) => return not("the file's `refinement` is not a refinement record"),
        },
        None if sol.extra.get("refinement_points").and_then(|v| v.as_u64()) > Some(0) => {
            return not("the file does not record its refinement points (`refinement`), so its final NLP cannot be rebuilt");
        }
        None => Refinement::default(),
    };
    match residual(sc, &m, &refinement, traj, terms) {
        Ok(x) => x,
        Err(e) => Optimality::NotChecked(e),
    }
}

/// The scaled stationarity residual of the module docs.
fn residual(
    sc: &Scenario,
    mult: &Multipliers,
    refinement: &Refinement,
    traj: &[Trajectory],
    terms: &TermSet,
) -> Result<Optimality, String> {
    let opts = SolveOptions {
        separation_margin: f64::INFINITY,
        terms: terms.clone(),
        ..SolveOptions::default()
    };
    let mut p4 = problem4(sc, &opts).map_err(|e| e.to_string())?;
    p4.set_collocation(mult.collocation_intervals);
    refinement.apply(&mut p4)?;
    // each vehicle on the file's knots (a re-plan's are the exact
    // remainder's), as the solve was
    p4.set_knots_of(traj).map_err(|e| {
        format!("the file's splines are not on the scenario's control points ({e})")
    })?;
    let x = p4
        .encode(traj)
        .map_err(|e| format!("the file's splines are not on the scenario's knots ({e})"))?;
    let nlp = p4.build(traj).map_err(|e| e.to_string())?;
    let (n, m) = (nlp.num_vars(), nlp.num_cons());
    // rows by name, in the NLP's order: two refinement points of one term
    // closer than the name's 6 decimals share a name, and the k-th
    // multiplier of a name (the file keeps the NLP's order) is the k-th row
    let mut index: HashMap<&str, Vec<usize>> = HashMap::new();
    for (i, r) in nlp.row_specs().iter().enumerate() {
        index.entry(r.name.as_str()).or_default().push(i);
    }
    let mut seen: HashMap<&str, usize> = HashMap::new();
    let mut lambda = vec![0.0; m];
    for (name, l) in &mult.rows {
        let k = seen.entry(name.as_str()).or_insert(0);
        let Some(&i) = index
            .get(name.as_str())
            .and_then(|v| v.get(*k).or(v.last()))
        else {
            return Err(format!(
                "the file has a multiplier of row `{name}`, which the final NLP rebuilt from the file does not have"
            ));
        };
        *k += 1;
        lambda[i] += *l;
    }
    let mut r = vec![0.0; n];
    nlp.gradient(&x, &mut r);
    let js = nlp.jacobian_structure();
    let mut vals = vec![0.0; js.rows.len()];
    nlp.jacobian_values(&x, &mut vals);
    for ((&i, &j), v) in js.rows.iter().zip(&js.cols).zip(&vals) {
        r[j] += v * lambda[i];
    }
    if r.iter().any(|v| !v.is_finite()) {
        return Err("the gradient or Jacobian is not finite at the file's point".into());
    }
    // per variable, the bound multiplier of the sign r allows either
    // cancels r_j (and counts in complementarity: |r_j| times the distance
    // to that bound) or is zero (r_j stays in stationarity), whichever is
    // smaller; rows: multiplier times distance to the bound its sign says
    let (xl, xu) = nlp.var_bounds();
    let mut err = vec![0.0; n];
    let mut z_l1 = 0.0;
    for j in 0..n {
        let bound = if xl[j] == xu[j] {
            Some(0.0)
        } else if r[j] > 0.0 && xl[j].is_finite() {
            Some(x[j] - xl[j])
        } else if r[j] < 0.0 && xu[j].is_finite() {
            Some(xu[j] - x[j])
        } else {
            None
        };
        err[j] = r[j].abs();
        if let Some(dist) = bound {
            if dist.abs() < 1.0 {
                z_l1 += r[j].abs();
                err[j] = r[j].abs() * dist.abs();
            }
        }
    }
    let mut c = vec![0.0; m];
    nlp.constraints(&x, &mut c);
    let (gl, gu) = nlp.con_bounds();
    let compl = (0..m)
        .map(|i| side(lambda[i], c[i], gl[i], gu[i]))
        .fold(0.0f64, f64::max);
    let l1 = lambda.iter().map(|l| l.abs()).sum::<f64>() + z_l1;
    let s_d = (l1 / (m + n).max(1) as f64).max(100.0) / 100.0;
    let (worst, big) = err
        .iter()
        .enumerate()
        .fold((0, 0.0f64), |b, (j, v)| if *v > b.1 { (j, *v) } else { b });
    let (residual, worst) = if compl > big {
        (compl / s_d, "the rows' complementarity".to_string())
    } else {
        (big / s_d, nlp.var_name(worst))
    };
    Ok(Optimality::Checked {
        residual,
        tolerance: ctp_solvers::Settings::default().optimality_tol,
        worst,
    })
}

/// Complementarity of one row: the multiplier times the distance to the
/// bound its sign says (in full where that bound is infinite), as the
/// SQP's test.
fn side(mult: f64, v: f64, lo: f64, hi: f64) -> f64 {
    let (bound, m) = if mult > 0.0 { (hi, mult) } else { (lo, -mult) };
    if mult == 0.0 {
        0.0
    } else if bound.is_finite() {
        m * (bound - v).abs()
    } else {
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario1() -> (Scenario, Problem4) {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/scenario1.json");
        let sc = Scenario::load(path).unwrap();
        let p4 = problem4(&sc, &SolveOptions::default()).unwrap();
        (sc, p4)
    }

    /// The envelope's term index and its rows for vehicle 0.
    fn envelope(p4: &Problem4) -> (usize, usize) {
        let k = p4
            .terms
            .vehicle
            .iter()
            .position(|t| t.name() == "envelope")
            .unwrap();
        (k, p4.terms.vehicle[k].rows(0).len())
    }

    #[test]
    fn a_refinement_row_adds_that_row_and_the_record_rebuilds_it() {
        let (_, mut p4) = scenario1();
        let start = p4.initial_guess();
        let n0 = p4.build(&start).unwrap().num_cons();
        let (k, n_rows) = envelope(&p4);
        assert!(n_rows > 1);
        // one row of the envelope at one place: one constraint, that row
        let rec = Refinement {
            path: vec![PathRow::Row(0, 0.123_4, k, 1)],
            pair: vec![],
        };
        rec.apply(&mut p4).unwrap();
        let nlp = p4.build(&start).unwrap();
        assert_eq!(nlp.num_cons(), n0 + 1);
        let row = p4.terms.vehicle[k].rows(0)[1].name.clone();
        let name = format!("{}.{row}[tau=0.123400]", p4.mission.vehicles[0].name);
        assert!(nlp.row_specs().iter().any(|r| r.name == name), "{name}");
        // the record of the problem says the same, through JSON
        let again = Refinement::of(&p4);
        let json = serde_json::to_value(&again).unwrap();
        assert_eq!(serde_json::from_value::<Refinement>(json).unwrap(), rec);
        // a second row at the same place joins the first
        p4.add_points(0, &[(0.123_4, k, 0), (0.123_4, k, 1)]);
        assert_eq!(p4.build(&start).unwrap().num_cons(), n0 + 2);
    }

    #[test]
    fn a_whole_term_record_adds_every_row_and_bad_rows_are_refused() {
        let (_, mut p4) = scenario1();
        let start = p4.initial_guess();
        let n0 = p4.build(&start).unwrap().num_cons();
        let (k, n_rows) = envelope(&p4);
        let old: Refinement =
            serde_json::from_str(&format!(r#"{{"path": [[0, 0.2512, {k}]], "pair": []}}"#))
                .unwrap();
        old.apply(&mut p4).unwrap();
        assert_eq!(p4.build(&start).unwrap().num_cons(), n0 + n_rows);
        let bad = Refinement {
            path: vec![PathRow::Row(0, 0.5, k, n_rows)],
            pair: vec![],
        };
        let err = bad.apply(&mut p4).unwrap_err();
        assert!(err.contains("row"), "{err}");
    }
}
