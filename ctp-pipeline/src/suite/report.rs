//! The report of a suite: per-backend table (solved under the quality rule,
//! worse optima, shifted geometric means), Dolan-Moré performance profiles
//! (E. D. Dolan, J. J. Moré, "Benchmarking optimization software with
//! performance profiles", Math. Programming 91, 2002) of time and
//! iterations, and the CUTEst-style per-case table.

use super::record::Record;
use super::spec::{ReportSettings, Spec};
use crate::quality::{best_objective, relative_gap, verdict, Mode, Verdict};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One step curve of a performance profile: `rho(tau)` is `points[k].1` for
/// `points[k].0 <= tau < points[k+1].0`, 0 below the first point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    /// Backend.
    pub backend: String,
    /// Breakpoints `(tau, rho)`, tau ascending from 1.
    pub points: Vec<(f64, f64)>,
}

/// A Dolan-Moré performance profile.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Profile {
    /// `time` or `iterations`.
    pub metric: String,
    /// Problems (cases).
    pub problems: usize,
    /// One curve per backend: the runs solved under the quality rule.
    pub curves: Vec<Curve>,
    /// One curve per backend counting worse optima as solved too (the
    /// profile without the quality rule; drawn dotted). Empty when not
    /// computed.
    #[serde(default)]
    pub converged_curves: Vec<Curve>,
    /// Largest finite ratio over all backends (1 if none).
    pub max_ratio: f64,
}

impl Profile {
    /// rho_s(tau) of backend `s`.
    pub fn rho(&self, backend: usize, tau: f64) -> f64 {
        rho(&self.curves[backend], tau)
    }
}

/// rho(tau) of one curve.
pub fn rho(c: &Curve, tau: f64) -> f64 {
    c.points
        .iter()
        .take_while(|p| p.0 <= tau)
        .last()
        .map_or(0.0, |p| p.1)
}

/// The Dolan-Moré profile of `values[p][s]` (problem p, solver s; `None` =
/// not solved; values must be > 0): r_ps = t_ps / min_s t_ps and
/// rho_s(tau) = |{p : r_ps <= tau}| / problems. A problem no backend solved
/// counts in the denominator and never in the numerator.
pub fn performance_profile(metric: &str, names: &[String], values: &[Vec<Option<f64>>]) -> Profile {
    let np = values.len();
    let mut ratios: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for row in values {
        let best = row.iter().flatten().copied().fold(f64::INFINITY, f64::min);
        if !best.is_finite() {
            continue;
        }
        for (s, v) in row.iter().enumerate() {
            if let Some(v) = v {
                ratios[s].push(v / best);
            }
        }
    }
    let mut max_ratio: f64 = 1.0;
    let curves = names
        .iter()
        .zip(ratios)
        .map(|(name, mut r)| {
            r.sort_by(f64::total_cmp);
            let mut points: Vec<(f64, f64)> = Vec::new();
            for (k, &t) in r.iter().enumerate() {
                max_ratio = max_ratio.max(t);
                let rho = (k + 1) as f64 / np.max(1) as f64;
                match points.last_mut() {
                    Some(last) if last.0 == t => last.1 = rho,
                    _ => points.push((t, rho)),
                }
            }
            if points.first().is_none_or(|p| p.0 > 1.0) {
                points.insert(0, (1.0, 0.0));
            }
            Curve {
                backend: name.clone(),
                points,
            }
        })
        .collect();
    Profile {
        metric: metric.to_string(),
        problems: np,
        curves,
        converged_curves: Vec::new(),
        max_ratio,
    }
}

/// Shifted geometric mean `exp(mean(ln(t + shift))) - shift` (NaN if empty).
pub fn shifted_geometric_mean(values: &[f64], shift: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let m = values.iter().map(|t| (t + shift).ln()).sum::<f64>() / values.len() as f64;
    m.exp() - shift
}

/// One row of the per-backend table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BackendRow {
    /// Backend.
    pub backend: String,
    /// Runs with a record.
    pub runs: usize,
    /// Solved under the quality rule.
    pub solved: usize,
    /// 100 * solved / cases.
    pub solved_pct: f64,
    /// Converged and verified, but at an objective worse than the case's
    /// best by more than the tolerance.
    #[serde(default)]
    pub worse_optima: usize,
    /// Shifted geometric mean of the solve time over every case, an
    /// unsolved (or missing) case counting at the time limit, s.
    pub sgm_time_s: f64,
    /// The same over the cases every backend solved (NaN if none).
    pub sgm_time_common_s: f64,
    /// Mean iterations over the cases every backend solved (NaN if none).
    pub mean_iterations_common: f64,
    /// Unsolved runs by label, worse optima apart (`check_fails`: converged
    /// but the fine-grid check fails; `unfinished`: converged, the check
    /// holds, but the pipeline does not count it a success;
    /// `evaluation_budget`: more evaluations than the budget; `missing`: no
    /// record).
    pub failures: BTreeMap<String, usize>,
}

/// One row of the per-case table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseRow {
    /// Case id.
    pub case: String,
    /// Records per backend in the suite's backend order (`None`: missing).
    pub results: Vec<Option<Record>>,
    /// The best objective of the runs that count (converged, verified,
    /// within the evaluation budget).
    #[serde(default)]
    pub best_objective: Option<f64>,
    /// Per backend: `solved`, `worse_optimum` or the failure label.
    #[serde(default)]
    pub verdicts: Vec<String>,
    /// Per backend: objective relative to the best, `(J - best) / |best|`.
    #[serde(default)]
    pub objective_gap: Vec<Option<f64>>,
}

/// The whole report of a suite.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Suite name.
    pub suite: String,
    /// Backends.
    pub backends: Vec<String>,
    /// Pipeline or single NLP.
    #[serde(default)]
    pub mode: Mode,
    /// Cases.
    pub cases: usize,
    /// Runs of the spec.
    pub runs: usize,
    /// Runs with a record.
    pub recorded: usize,
    /// Shift of the geometric means, s.
    pub sgm_shift_s: f64,
    /// The report settings of the spec.
    pub settings: ReportSettings,
    /// Per backend.
    pub backend_rows: Vec<BackendRow>,
    /// Profile of solve times.
    pub profile_time: Profile,
    /// Profile of iterations (each count taken as at least 1).
    pub profile_iterations: Profile,
    /// Per case.
    pub case_rows: Vec<CaseRow>,
    /// The distinct builds of the records (more than one: the records were
    /// made by differently built binaries or wheels).
    pub builds: Vec<super::record::BuildInfo>,
    /// Closed-loop simulations (the spec's `simulate` section): their
    /// distributions per scenario, disturbance and backend.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub simulations: Vec<super::montecarlo::SimGroup>,
}

/// The verdicts of one case's records under the quality rule, and the best
/// objective.
fn case_verdicts(row: &[Option<Record>], st: &ReportSettings) -> (Vec<Verdict>, Option<f64>) {
    let in_budget = |r: &Record| st.max_evaluations.exceeded(&r.evaluations).is_empty();
    let best = best_objective(row.iter().map(|r| {
        r.as_ref()
            .filter(|r| r.solved && in_budget(r))?
            .compared_objective()
    }));
    let v = row
        .iter()
        .map(|r| match r {
            None => Verdict::Failed("missing".into()),
            Some(r) if r.solved && !in_budget(r) => Verdict::Failed("evaluation_budget".into()),
            Some(r) => {
                let failure = r.failure().unwrap_or_else(|| "no_objective".into());
                verdict(
                    r.solved,
                    r.compared_objective(),
                    best,
                    st.objective_rtol,
                    &failure,
                )
            }
        })
        .collect();
    (v, best)
}

/// The records of a spec's runs as a case x backend grid.
type Grid = Vec<Vec<Option<Record>>>;
/// Per case: the verdict of each backend and the best objective.
type Judged = Vec<(Vec<Verdict>, Option<f64>)>;

/// The selected records in the grid of the spec's cases x backends.
fn grid_of(spec: &Spec, cases: &[String], selected: &[Option<Record>]) -> Grid {
    let mut grid: Grid = vec![vec![None; spec.backends.len()]; cases.len()];
    for (run, rec) in spec.runs.iter().zip(selected) {
        let p = cases.iter().position(|c| *c == run.case).expect("case");
        let s = spec
            .backends
            .iter()
            .position(|b| *b == run.backend)
            .expect("backend");
        grid[p][s] = rec.clone();
    }
    grid
}

/// The row of backend `s`: solved counts, failures by verdict, the
/// shifted geometric means of time (an unsolved run counts at its time
/// limit) and the means over the cases every backend solved (`common`).
fn backend_row(
    spec: &Spec,
    grid: &Grid,
    judged: &Judged,
    common: &[usize],
    s: usize,
    limit: f64,
) -> BackendRow {
    let st = &spec.report;
    let solved = |p: usize| judged[p].0[s].is_solved();
    let mut failures = BTreeMap::new();
    let mut times = Vec::new();
    let mut worse = 0;
    for (p, row) in grid.iter().enumerate() {
        match (&judged[p].0[s], &row[s]) {
            (Verdict::Solved, Some(r)) => times.push(r.solve_time_s),
            (v, r) => {
                if *v == Verdict::WorseOptimum {
                    worse += 1;
                } else {
                    *failures.entry(v.label().to_string()).or_insert(0) += 1;
                }
                times.push(r.as_ref().map_or(limit, |r| r.time_limit_s));
            }
        }
    }
    let rec = |p: usize| grid[p][s].as_ref().expect("solved");
    let ct: Vec<f64> = common.iter().map(|&p| rec(p).solve_time_s).collect();
    let it: f64 = common.iter().map(|&p| rec(p).iterations as f64).sum();
    let nsolved = (0..grid.len()).filter(|&p| solved(p)).count();
    BackendRow {
        backend: spec.backends[s].clone(),
        runs: grid.iter().filter(|row| row[s].is_some()).count(),
        solved: nsolved,
        solved_pct: 100.0 * nsolved as f64 / grid.len().max(1) as f64,
        worse_optima: worse,
        sgm_time_s: shifted_geometric_mean(&times, st.sgm_shift_s),
        sgm_time_common_s: shifted_geometric_mean(&ct, st.sgm_shift_s),
        mean_iterations_common: if common.is_empty() {
            f64::NAN
        } else {
            it / common.len() as f64
        },
        failures,
    }
}

/// The time and iteration performance profiles of the solved runs; the
/// converged curves also count worse optima.
fn profiles(spec: &Spec, grid: &Grid, judged: &Judged) -> (Profile, Profile) {
    let st = &spec.report;
    let metric = |f: &dyn Fn(&Record) -> f64, worse_too: bool| -> Vec<Vec<Option<f64>>> {
        grid.iter()
            .enumerate()
            .map(|(p, row)| {
                row.iter()
                    .enumerate()
                    .map(|(s, r)| {
                        let v = &judged[p].0[s];
                        let counts = v.is_solved() || (worse_too && *v == Verdict::WorseOptimum);
                        r.as_ref().filter(|_| counts).map(f)
                    })
                    .collect()
            })
            .collect()
    };
    let shift = st.profile_shift_s;
    let time = move |r: &Record| (r.solve_time_s + shift).max(1e-9);
    let iters = |r: &Record| r.iterations.max(1) as f64;
    let profile = |name: &str, f: &dyn Fn(&Record) -> f64| {
        let mut p = performance_profile(name, &spec.backends, &metric(f, false));
        let q = performance_profile(name, &spec.backends, &metric(f, true));
        p.max_ratio = p.max_ratio.max(q.max_ratio);
        p.converged_curves = q.curves;
        p
    };
    let profile_time = profile("time", &time);
    let profile_iterations = profile("iterations", &iters);
    (profile_time, profile_iterations)
}

/// One row per case: its records, verdicts and objective gaps to the best.
fn case_rows(cases: Vec<String>, grid: Grid, judged: Judged) -> Vec<CaseRow> {
    cases
        .into_iter()
        .zip(grid)
        .zip(judged)
        .map(|((case, results), (verdicts, best))| CaseRow {
            objective_gap: results
                .iter()
                .map(|r| {
                    let j = r.as_ref()?.compared_objective()?;
                    best.map(|b| relative_gap(j, b))
                })
                .collect(),
            case,
            results,
            best_objective: best,
            verdicts: verdicts.iter().map(|v| v.label().to_string()).collect(),
        })
        .collect()
}

impl Report {
    /// The report of the spec's runs (`selected` as
    /// [`super::select`] gives them).
    pub fn new(spec: &Spec, selected: &[Option<Record>]) -> Report {
        let st = &spec.report;
        let nb = spec.backends.len();
        let cases = spec.cases();
        let limit = spec
            .runs
            .iter()
            .map(|r| r.settings.time_limit_s)
            .fold(0.0, f64::max);
        let grid = grid_of(spec, &cases, selected);
        let judged: Judged = grid.iter().map(|row| case_verdicts(row, st)).collect();
        let common: Vec<usize> = (0..cases.len())
            .filter(|&p| (0..nb).all(|s| judged[p].0[s].is_solved()))
            .collect();
        let backend_rows = (0..nb)
            .map(|s| backend_row(spec, &grid, &judged, &common, s, limit))
            .collect();
        let (profile_time, profile_iterations) = profiles(spec, &grid, &judged);
        let case_rows = case_rows(cases, grid, judged);
        Report {
            suite: spec.name.clone(),
            backends: spec.backends.clone(),
            mode: spec.mode(),
            cases: spec.cases().len(),
            runs: spec.runs.len(),
            recorded: selected.iter().filter(|r| r.is_some()).count(),
            sgm_shift_s: st.sgm_shift_s,
            settings: st.clone(),
            backend_rows,
            profile_time,
            profile_iterations,
            case_rows,
            simulations: super::montecarlo::groups(&selected.iter().flatten().collect::<Vec<_>>()),
            builds: selected.iter().flatten().fold(Vec::new(), |mut v, r| {
                if !v.contains(&r.build) {
                    v.push(r.build.clone());
                }
                v
            }),
        }
    }

    /// The per-backend table (markdown).
    pub fn backend_table(&self) -> String {
        let mut s = String::from(
            "| backend | solved | solved % | worse optima | SGM time s (all, unsolved at the limit) | SGM time s (solved by all) | mean iterations (solved by all) | failures |\n|---|---:|---:|---:|---:|---:|---:|---|\n"
        );
        for r in &self.backend_rows {
            let fails = if r.failures.is_empty() {
                "-".to_string()
            } else {
                r.failures
                    .iter()
                    .map(|(k, v)| format!("{k}: {v}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            s += &format!(
                "| {} | {}/{} | {:.1} | {} | {} | {} | {} | {} |\n",
                r.backend,
                r.solved,
                self.cases,
                r.solved_pct,
                r.worse_optima,
                fmt_num(r.sgm_time_s, 3),
                fmt_num(r.sgm_time_common_s, 3),
                fmt_num(r.mean_iterations_common, 1),
                fails
            );
        }
        s
    }

    fn intro(&self) -> String {
        let mut s = String::new();
        if self.builds.len() > 1 {
            s += &format!(
                "**The records come from {} different builds** (ctp version, Ipopt, debug): compare with care. ",
                self.builds.len()
            );
        }
        for b in &self.builds {
            s += &format!(
                "ctp {}, Ipopt {}compiled in{}. ",
                b.ctp_version,
                if b.ipopt { "" } else { "not " },
                if b.debug_assertions {
                    ", **debug build**"
                } else {
                    ""
                }
            );
        }
        let st = &self.settings;
        s += &format!(
            "{} cases x {} backends = {} runs, {} recorded. ",
            self.cases,
            self.backends.len(),
            self.runs,
            self.recorded
        );
        s += match self.mode {
            Mode::Pipeline => "Mode: pipeline — every backend runs the whole pipeline (coarse grids, refinement, check); each backend's iterates decide where refinement adds rows, so backends solve different sequences of NLPs. Solved = converged, the independent 20x fine-grid check holds, ",
            Mode::SingleNlp => "Mode: single NLP — every backend solves exactly the same NLP (the final grid from the first guess, no coarse grids, no refinement; the NLP fingerprint is in each record). Solved = the NLP's own verdict is converged (the 20x fine-grid check of the mission is reported apart, column `check`), ",
        };
        s += &format!(
            "and the objective within {:.0e} relative of the best objective any backend reached on the case (otherwise a worse optimum). ",
            st.objective_rtol
        );
        let b = &st.max_evaluations;
        let budget: Vec<String> = [
            ("objective", b.objective),
            ("gradient", b.gradient),
            ("constraints", b.constraints),
            ("Jacobian", b.jacobian),
            ("Hessian", b.hessian),
        ]
        .iter()
        .filter_map(|(k, v)| v.map(|v| format!("{k} {v}")))
        .collect();
        if !budget.is_empty() {
            s += &format!(
                "Evaluation budget (a run above it is not solved): {}. ",
                budget.join(", ")
            );
        }
        s += &format!(
            "SGM = shifted geometric mean, shift {} s. Times are wall times of each run (one process or task per run, single-threaded; the median over the repeats); only ratios within one suite run are meaningful.\n\n",
            self.sgm_shift_s
        );
        s
    }

    /// The markdown report.
    pub fn markdown(&self) -> String {
        let mut s = format!("# Benchmark suite `{}`\n\n", self.suite);
        s += &self.intro();
        s += "## Per backend\n\n";
        s += &self.backend_table();
        s += "\n## Performance profiles (Dolan-Moré)\n\n";
        s += &format!(
            "rho(tau) = share of the cases a backend solved within tau times the best backend's time (iterations){}; rho(1) = share of wins (ties count for each), rho at the largest ratio = share solved. Figures: solid and dashed lines count the solved runs, dotted lines (same colour) also count worse optima. Iterations are not comparable across backends of different kinds (the ALM counts outer iterations).\n\n",
            if self.settings.profile_shift_s > 0.0 {
                format!(
                    ", times shifted by {} s in the ratios",
                    self.settings.profile_shift_s
                )
            } else {
                String::new()
            }
        );
        s += "| backend | time rho(1) | time rho(2) | time rho(4) | time rho(max) | iterations rho(1) | iterations rho(2) | iterations rho(max) | rho(max) with worse optima |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|\n";
        for (k, b) in self.backends.iter().enumerate() {
            let (t, i) = (&self.profile_time, &self.profile_iterations);
            let with_worse = t
                .converged_curves
                .get(k)
                .map_or(f64::NAN, |c| rho(c, f64::INFINITY));
            s += &format!(
                "| {b} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |\n",
                t.rho(k, 1.0),
                t.rho(k, 2.0),
                t.rho(k, 4.0),
                t.rho(k, f64::INFINITY),
                i.rho(k, 1.0),
                i.rho(k, 2.0),
                i.rho(k, f64::INFINITY),
                with_worse
            );
        }
        s += "\nFigures: `profile-time.svg`, `profile-iterations.svg`.\n\n## Per case\n\n";
        s += &self.case_table();
        s += &self.sweep_table();
        s += &super::montecarlo::markdown(&self.simulations);
        s += &self.messages();
        s
    }

    fn case_table(&self) -> String {
        let single = self.mode == Mode::SingleNlp;
        let mut s = String::from("| case | N_v | N_c | m | backend | verdict | status | check | iterations | evaluations (f, grad, g, J, H) | time s | J | J vs best | max violation |");
        s += if single {
            " NLP objective | NLP max violation | KKT residual |\n|---|---:|---:|---:|---|---|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|\n"
        } else {
            "\n|---|---:|---:|---:|---|---|---|---|---:|---|---:|---:|---:|---:|\n"
        };
        for row in &self.case_rows {
            let head = row.results.iter().flatten().next();
            for (k, r) in row.results.iter().enumerate() {
                let (c, nv, nc, m) = match (k, head) {
                    (0, Some(h)) => (
                        row.case.clone(),
                        h.vehicles.to_string(),
                        h.collocation.to_string(),
                        h.control_points.to_string(),
                    ),
                    (0, None) => (
                        row.case.clone(),
                        String::new(),
                        String::new(),
                        String::new(),
                    ),
                    _ => Default::default(),
                };
                let verdict = row.verdicts.get(k).map_or("-", |v| v.as_str());
                let Some(r) = r else {
                    s += &format!(
                        "| {c} | {nv} | {nc} | {m} | {} | missing | | | | | | | | |{}\n",
                        self.backends[k],
                        if single { " | | |" } else { "" }
                    );
                    continue;
                };
                let e = r.evaluations;
                let gap = row
                    .objective_gap
                    .get(k)
                    .copied()
                    .flatten()
                    .map_or("-".into(), |g| format!("{g:+.1e}"));
                s += &format!(
                    "| {c} | {nv} | {nc} | {m} | {} | {verdict} | {} | {} | {} | {}, {}, {}, {}, {} | {} | {} | {gap} | {} |",
                    r.backend,
                    r.status,
                    check_word(r.check_holds),
                    r.iterations,
                    e[0],
                    e[1],
                    e[2],
                    e[3],
                    e[4],
                    fmt_times(r),
                    r.objective.map_or("-".into(), |j| format!("{j:.6}")),
                    r.max_violation.map_or("-".into(), |v| format!("{v:.1e}")),
                );
                if single {
                    s += &match &r.nlp {
                        Some(v) => format!(
                            " {:.8} | {:.1e} | {:.1e} |",
                            v.objective, v.max_violation, v.kkt_residual
                        ),
                        None => " - | - | - |".into(),
                    };
                }
                s += "\n";
            }
        }
        s
    }

    /// The independent continuous sweep of every record that has one
    /// (`settings.sweep`): per run the worst violation over every path and
    /// pairwise row, where, and of the certified rows; `MISSED` where the
    /// check holds and the sweep finds more than the tolerance.
    fn sweep_table(&self) -> String {
        let swept: Vec<&Record> = self
            .case_rows
            .iter()
            .flat_map(|r| r.results.iter().flatten())
            .filter(|r| r.sweep.is_some())
            .collect();
        let Some(first) = swept.first().and_then(|r| r.sweep.as_ref()) else {
            return String::new();
        };
        let missed = swept.iter().filter(|r| r.sweep_missed()).count();
        let mut s = format!(
            "\n## Continuous sweep (independent)\n\nEvery path and pairwise row of each solution on {} samples per collocation interval, refined by nested grid search at the lowest local minima (`ctp_model::sweep`); tolerance {:.0e} scaled. `MISSED`: the check holds but the sweep finds a row violated by more than the tolerance. {} of {} swept runs missed.\n\n",
            first.samples_per_interval,
            first.tolerance,
            missed,
            swept.len()
        );
        s += "| case | backend | status | check | sweep | worst violation | where | certified violation | certified / sampled rows |\n|---|---|---|---|---|---:|---|---:|---|\n";
        for r in swept {
            let w = r.sweep.as_ref().expect("filtered");
            let verdict = if r.sweep_missed() {
                "MISSED"
            } else if w.holds() {
                "holds"
            } else {
                "violated"
            };
            s += &format!(
                "| {} | {} | {} | {} | {verdict} | {:.1e} | {} | {:.1e} | {} / {} |\n",
                r.case,
                r.backend,
                r.status,
                check_word(r.check_holds),
                w.worst_violation,
                w.worst.as_deref().unwrap_or("-"),
                w.certified_violation,
                w.certified_rows,
                w.sampled_rows
            );
        }
        s
    }

    fn messages(&self) -> String {
        let errors: Vec<&Record> = self
            .case_rows
            .iter()
            .flat_map(|r| r.results.iter().flatten())
            .filter(|r| !r.message.is_empty())
            .collect();
        let mut s = String::new();
        if !errors.is_empty() {
            s += "\nMessages:\n\n";
            for r in errors {
                s += &format!(
                    "- {} / {}: {}: {}\n",
                    r.case, r.backend, r.status, r.message
                );
            }
        }
        s
    }
}

/// The median time, with the spread `(min-max)` when there are repeats.
fn fmt_times(r: &Record) -> String {
    if r.times_s.len() > 1 {
        let lo = r.times_s.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = r.times_s.iter().copied().fold(0.0, f64::max);
        format!("{:.3} ({lo:.3}-{hi:.3})", r.solve_time_s)
    } else {
        format!("{:.3}", r.solve_time_s)
    }
}

fn fmt_num(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "-".into()
    }
}

/// The check's verdict of a run as the report tables write it.
fn check_word(holds: Option<bool>) -> &'static str {
    match holds {
        Some(true) => "holds",
        Some(false) => "fails",
        None => "-",
    }
}
