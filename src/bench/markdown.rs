//! The report of `ctp bench` as markdown, and where `--out` writes it.

use super::report::BenchReport;
use super::{fastest_ratios, separation_label, utc_date, CONTROL_POINTS, NC_FULL, SCALING_SEED};
use crate::CtpError;
use std::path::PathBuf;

/// Where `ctp bench --out PATH` writes: `PATH` and `PATH` with the
/// extension `.json` when `PATH` ends in `.md` (`--out docs/results.md`),
/// else `PATH.md` and `PATH.json`.
pub fn report_paths(out: &str) -> (PathBuf, PathBuf) {
    let p = PathBuf::from(out);
    if p.extension().is_some_and(|e| e == "md") {
        (p.clone(), p.with_extension("json"))
    } else {
        (
            PathBuf::from(format!("{out}.md")),
            PathBuf::from(format!("{out}.json")),
        )
    }
}

impl BenchReport {
    /// Write the markdown report and the JSON record ([`report_paths`]),
    /// creating the folder.
    pub fn write(&self, out: &str) -> Result<(PathBuf, PathBuf), CtpError> {
        let (md, json) = report_paths(out);
        let io = |p: &std::path::Path, source| CtpError::Io {
            path: p.display().to_string(),
            source,
        };
        if let Some(dir) = md.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        }
        std::fs::write(&md, self.markdown()).map_err(|e| io(&md, e))?;
        let text = serde_json::to_string_pretty(self).expect("reports serialize");
        std::fs::write(&json, text).map_err(|e| io(&json, e))?;
        Ok((md, json))
    }
}

fn ms(s: f64) -> String {
    format!("{:.3}", s * 1e3)
}

fn exp(e: Option<f64>) -> String {
    e.map_or("-".into(), |v| format!("{v:.2}"))
}

impl BenchReport {
    /// The markdown report.
    pub fn markdown(&self) -> String {
        let m = &self.meta;
        let provenance = format!(
            "Measured {} on {}, at commit `{}`, by `{}` (the command writes this report; run it again to refresh it).",
            utc_date(m.started_unix_s),
            if m.machine.is_empty() { "an unrecorded machine" } else { &m.machine },
            if m.commit.is_empty() { "unknown" } else { &m.commit },
            if m.command.is_empty() { "ctp bench" } else { &m.command },
        );
        let mut s = format!(
            "# ctp bench{}\n\nctp {}, {} CPU(s), load average {:.2} / {:.2} / {:.2} at the start and {:.2} / {:.2} / {:.2} at the end, {:.0} s in all; time limit {} s per solve.\n\n\
             {}\n\n\
             **Only ratios within this one run are meaningful**: the machine is shared and noisy, absolute times move with the load. Single-regime solves (b) and peer solves (c): the fastest of {} run(s) each (the runs agree in everything but time).\n\n",
            if m.quick { " --quick" } else { "" },
            m.version,
            m.cpus,
            m.load_start[0], m.load_start[1], m.load_start[2],
            m.load_end[0], m.load_end[1], m.load_end[2],
            m.total_s,
            m.time_limit_s,
            provenance,
            m.solve_repeats.max(1),
        );
        s += &self.evals_markdown();
        s += &self.solves_markdown();
        s += &self.peer_markdown();
        s += &self.exprs_markdown();
        s += &self.scaling_markdown();
        s
    }

    /// Section (a): sizes, build and evaluation times, Hessian profiles.
    fn evals_markdown(&self) -> String {
        let mut s = String::new();
        s += &format!("## (a) Model build and one evaluation (N_c = {NC_FULL}, m = {CONTROL_POINTS}, median)\n\n");
        s += "| scenario | variables | rows | Jacobian nnz | Hessian nnz | reps | build ms | f ms | grad ms | g ms | J ms | H ms |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
        for e in &self.evals {
            s += &format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                e.scenario,
                e.sizes[0],
                e.sizes[1],
                e.sizes[2],
                e.sizes[3],
                e.repetitions,
                ms(e.build_s),
                ms(e.eval_s[0]),
                ms(e.eval_s[1]),
                ms(e.eval_s[2]),
                ms(e.eval_s[3]),
                ms(e.eval_s[4])
            );
        }
        for e in &self.evals {
            let total: f64 = e.hessian_profile.iter().map(|p| p.time_s).sum();
            s += &format!(
                "\nHessian profile of {} by term kind (term by term, {} ms in all):\n\n| term kind | terms | ms | share | us/term |\n|---|---:|---:|---:|---:|\n",
                e.scenario,
                ms(total)
            );
            for p in &e.hessian_profile {
                s += &format!(
                    "| {} | {} | {} | {:.1}% | {:.2} |\n",
                    p.kind,
                    p.terms,
                    ms(p.time_s),
                    100.0 * p.time_s / total.max(1e-300),
                    p.time_s * 1e6 / p.terms.max(1) as f64
                );
            }
        }
        s
    }

    /// Section (b): one row per solve.
    fn solves_markdown(&self) -> String {
        let m = &self.meta;
        let mut s = String::new();
        s += &format!(
            "\n## (b) Solves (m = {CONTROL_POINTS}; single = one solve on N_c = {} from the straight-line start, no multiresolution, no refinement; pipeline = multiresolution + refinement)\n\n",
            m.solve_grid
        );
        s += "| scenario | solver | regime | N_c | status | fine-grid check | iterations | wall s | backend s | eval s | other s | eval share | objective |\n|---|---|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|\n";
        for r in &self.solves {
            s += &format!(
                "| {} | {} | {} | {} | {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.0}% | {:.10} |\n",
                r.scenario,
                r.solver,
                r.regime,
                r.collocation,
                r.status,
                if r.check_holds { "holds" } else { "fails" },
                r.iterations,
                r.wall_s,
                r.backend_s,
                r.eval_s,
                r.other_s(),
                100.0 * r.eval_s / r.backend_s.max(1e-300),
                r.objective
            );
        }
        s
    }

    /// Section (c): the CasADi peer and the ratios against it.
    fn peer_markdown(&self) -> String {
        let m = &self.meta;
        let mut s = String::new();
        s += &format!(
            "\n## (c) CasADi + Ipopt peer (N_c = {}, m = {CONTROL_POINTS}, single solve)\n\n",
            m.solve_grid
        );
        if !self.peer.note.is_empty() {
            s += &format!("{}\n\n", self.peer.note);
        }
        if !self.peer.rows.is_empty() {
            s += "Solve times exclude the model build on both sides (ctp: the backend call; CasADi: the `solver(...)` call); the build ratio is in the second column of the ratio table.\n\n";
            s += "| scenario | build s | solve s | of it evaluations s | iterations | status | objective |\n|---|---:|---:|---:|---:|---|---:|\n";
            for p in &self.peer.rows {
                s += &format!(
                    "| {} | {:.2} | {:.2} | {:.2} | {} | {} | {:.10} |\n",
                    p.scenario, p.build_s, p.solve_s, p.eval_s, p.iterations, p.status, p.objective
                );
            }
            s += "\n| scenario | ctp backend | converged | ctp solve / CasADi solve | (ctp build + solve) / (CasADi build + solve) | ctp evaluations / CasADi evaluations | objective rel. diff | ctp objective no worse |\n|---|---|---|---:|---:|---:|---:|---|\n";
            for r in &self.peer.ratios {
                s += &format!(
                    "| {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.1e} | {} |\n",
                    r.scenario,
                    r.solver,
                    if r.converged { "yes" } else { "no" },
                    r.solve_ratio,
                    r.total_ratio,
                    r.eval_ratio,
                    r.objective_rel_diff,
                    if r.objective_no_worse { "yes" } else { "no" }
                );
            }
            s += "\nFor the Ipopt backend (the same algorithm as the peer, on rows equal to the peer's wherever |d| >= R/2; the iteration counts above say how far the two Ipopt versions agree) the evaluation ratio compares the derivative code per solve; the rest of its time is Ipopt's own (Debian's Ipopt 3.11 with MUMPS 5.5, the peer's is the Ipopt 3.14 and MUMPS 5.8 bundled with CasADi).\n";
            s += "\n";
            for r in fastest_ratios(&self.peer.ratios) {
                s += &format!(
                    "- **{}: fastest ctp backend / CasADi = {:.2}** ({}{}, solve times; objective {} CasADi's, {:.1e} relative)\n",
                    r.scenario,
                    r.solve_ratio,
                    r.solver,
                    if r.converged { "" } else { ", not converged" },
                    if r.objective_no_worse {
                        "no worse than"
                    } else {
                        "above"
                    },
                    r.objective_rel_diff
                );
            }
        }
        s
    }

    /// Section (e): expression terms against Rust.
    fn exprs_markdown(&self) -> String {
        let mut s = String::new();
        if !self.exprs.is_empty() {
            s += "\n## (e) Expression terms against the same terms in Rust (flat kernel, Jacobian + Hessian, best of 5)\n\n| term | expression | expression ns | Rust ns | expression / Rust |\n|---|---|---:|---:|---:|\n";
            for r in &self.exprs {
                s += &format!(
                    "| {} | `{}` | {:.0} | {:.0} | {:.2} |\n",
                    r.term,
                    r.expr,
                    r.expr_ns,
                    r.rust_ns,
                    r.expr_ns / r.rust_ns
                );
            }
        }
        s
    }

    /// Section (d): the scaling cases and their power-law fits.
    fn scaling_markdown(&self) -> String {
        let mut s = String::new();
        let sc = &self.scaling;
        s += &format!(
            "\n## (d) Scaling on generated scenarios (`ctp generate --seed {SCALING_SEED}`, {} single solve, m = {CONTROL_POINTS}, each case in a child process)\n\nTwo regimes: every separation row (the peer's NLP of (b) and (c)), and the rows of the pairs within reach (the default separation margin of 3000 m at the straight-line start, with the rows of pairs that come within reach later added by a re-screening stage, as `ctp solve` builds the problem).\n\n",
            sc.solver
        );
        s += "| separation rows | N_v | N_c | status | iterations | total s | ms / iteration | eval share | variables | rows | Jacobian nnz | Hessian nnz | peak RSS MB |\n|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
        for c in &sc.cases {
            s += &format!(
                "| {} | {} | {} | {} | {} | {:.2} | {:.1} | {:.0}% | {} | {} | {} | {} | {:.1} |\n",
                separation_label(c.within_reach),
                c.vehicles,
                c.collocation,
                c.status,
                c.iterations,
                c.solve_s,
                c.per_iteration_s() * 1e3,
                100.0 * c.eval_s / c.solve_s.max(1e-300),
                c.sizes[0],
                c.sizes[1],
                c.sizes[2],
                c.sizes[3],
                c.peak_rss_kb as f64 / 1024.0
            );
        }
        for e in &sc.errors {
            s += &format!("\nfailed case: {e}\n");
        }
        s += "\nCases stopped by the time limit still give a valid time per iteration. Growth (least squares on logs over every case of the regime with iterations, y ~ N_c^a N_v^b):\n";
        for (wr, fits) in [(false, &sc.fits), (true, &sc.fits_within_reach)] {
            if fits.is_empty() {
                continue;
            }
            s += &format!("\n{}:\n\n", separation_label(wr));
            for f in fits {
                s += &format!(
                    "- {}: grows as N_c^{} N_v^{} (R^2 {:.2}, {} cases)\n",
                    f.quantity,
                    exp(f.exponent_nc),
                    exp(f.exponent_nv),
                    f.r2,
                    f.points
                );
            }
        }
        s
    }
}
