//! Ipopt 3.11 through a small own binding to its C interface
//! (`/usr/include/coin/IpStdCInterface.h`, Debian's coinor-libipopt-dev).
//!
//! * Exact derivatives: the [`Nlp`] Jacobian in coordinate form and the lower
//!   triangle of the Hessian of the Lagrangian (Ipopt also wants the lower
//!   triangle), index style 0.
//! * Infinite bounds become `∓bound_inf` (Ipopt's `nlp_{lower,upper}_bound_inf`,
//!   which ctp sets to the same value).
//! * Options ([`crate::options::IpoptOptions`], the only copy of ctp's
//!   values, and the table [`crate::options::IPOPT`]): `tol ←
//!   optimality_tol`, `constr_viol_tol ← feasibility_tol`, `max_iter ←
//!   max_iterations`, `max_cpu_time ← time_limit_s` (the intermediate
//!   callback also stops on *wall* time), ctp's `print_level` mapped to
//!   Ipopt's, always `sb yes` (no banner); ctp's own defaults, each
//!   measured on the bundled and generated scenarios (their docs):
//!   `mumps_pivot_order` (SCOTCH), `mumps_mem_percent`,
//!   `perturb_inc_fact`, and `mu_strategy` on cold starts. A warm start
//!   sets `warm_start_init_point yes` with the given `lambda` and `z`, and
//!   small `warm_start_bound_push`, `warm_start_mult_bound_push` and
//!   `mu_init` so that a point near the solution is not pushed away.
//!   `Settings::options` are passed through last (so they win), each with
//!   its type from the table.
//! * Multipliers: Ipopt's Lagrangian is `f + g^T λ - z_L^T x + z_U^T x` with
//!   `z_L, z_U >= 0`, so `Outcome::lambda = mult_g` and
//!   `Outcome::z = z_U - z_L` (the convention of [`Outcome`]); a warm start
//!   splits `z` back into `z_L = max(-z, 0)`, `z_U = max(z, 0)`.
//! * History: one [`IterRecord`] per call of Ipopt's intermediate callback
//!   (`iter`, `obj`, `inf_pr`, `inf_du`, `alpha_pr` as step length, `mu` as
//!   penalty). Ipopt's `inf_pr`/`inf_du` are those of its internal (scaled,
//!   slack-reformulated) problem; the final `max_violation` and
//!   `kkt_residual` of the [`Outcome`] are recomputed here on the original
//!   problem.
//! * Callbacks return `false` on non-finite values so that Ipopt can cut the
//!   step back; panics in callbacks are caught (never unwound across the FFI)
//!   and reported as [`SolverError::Internal`].
//! * Ipopt with MUMPS is not thread-safe: every solve holds a process-wide
//!   mutex from `CreateIpoptProblem` to `FreeIpoptProblem`, so the backend can
//!   be used from many threads (solves are then serialized).
//! * MUMPS's SCOTCH ordering draws from SCOTCH's random generator, whose
//!   state lives in the process: without a reset a solve's iterates differed
//!   in the last bits from the same solve run first in a fresh process
//!   (tests/ipopt_determinism.rs). Under the mutex, each solve first calls
//!   `SCOTCH_randomReset` (build.rs links libscotch when it finds it), so a
//!   solve does not depend on the solves before it.

use crate::api::*;
use crate::eval::all_finite;
use crate::options::{IpoptOptions, IpoptValue};
use ctp_autodiff::Nlp;
use std::ffi::{c_char, c_int, c_void, CString};
use std::sync::Mutex;
use std::time::Instant;

mod callbacks;
mod ffi;

use callbacks::{eval_f, eval_g, eval_grad_f, eval_h, eval_jac_g, intermediate, Ctx};

/// Resets SCOTCH's random generator to its initial state, so that MUMPS's
/// SCOTCH ordering of this solve does not depend on the solves before it.
/// Callers hold `IPOPT_LOCK`.
fn reset_scotch_random() {
    // SAFETY: no arguments, no result; under IPOPT_LOCK no other solve is
    // ordering at the same time.
    #[cfg(ctp_scotch)]
    unsafe {
        ffi::SCOTCH_randomReset()
    };
}

/// While alive (one solve, under `IPOPT_LOCK`), glibc's `malloc` serves
/// every request from its heap and keeps freed memory: `M_MMAP_MAX 0`,
/// `M_TRIM_THRESHOLD` 1 GiB; dropped, the two return to glibc's defaults
/// (65536 and 128 KiB; the trim threshold then stays fixed instead of
/// following the largest mapping freed).
///
/// MUMPS allocates its factor and working space afresh for every
/// factorization (tens of MB at N_c = 100) and frees them after: with
/// glibc's defaults each is a new mapping whose pages the kernel zeroes
/// again on first touch. On the 8-aircraft single solve of `ctp bench`
/// (every separation row, 72 iterations, about 200 factorizations) that
/// was 2.4-3.0 s of system time in 20-27 s; with the heap kept it is
/// 0.2 s (one run each of several, this machine; the wall times vary by
/// 20 % between runs). A similar setting for the whole process
/// (`GLIBC_TUNABLES` with an mmap threshold of 256 MB and a trim threshold
/// of 1 GiB) made the ALM's solve of that case 15-20 % slower (two runs
/// each), hence only for Ipopt's solves.
struct KeepFreedMemory;

impl KeepFreedMemory {
    fn new() -> Self {
        // SAFETY: mallopt only changes allocator parameters; it is
        // thread-safe in glibc.
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        unsafe {
            ffi::mallopt(ffi::M_MMAP_MAX, 0);
            ffi::mallopt(ffi::M_TRIM_THRESHOLD, 1 << 30);
        }
        KeepFreedMemory
    }
}

impl Drop for KeepFreedMemory {
    fn drop(&mut self) {
        // SAFETY: as in `new`.
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        unsafe {
            ffi::mallopt(ffi::M_MMAP_MAX, 65536);
            ffi::mallopt(ffi::M_TRIM_THRESHOLD, 128 * 1024);
        }
    }
}

/// Serializes every Ipopt solve in the process (MUMPS is not thread-safe).
static IPOPT_LOCK: Mutex<()> = Mutex::new(());

/// The Ipopt backend (cargo feature `ipopt`).
pub struct Ipopt;

/// Owns an `IpoptProblem` and frees it on drop.
struct Handle(ffi::IpoptProblem);

impl Drop for Handle {
    fn drop(&mut self) {
        // SAFETY: created by CreateIpoptProblem and freed exactly once.
        unsafe { ffi::FreeIpoptProblem(self.0) }
    }
}

impl Handle {
    fn option(&self, key: &str, val: IpoptValue<'_>) -> Result<(), SolverError> {
        let bad = |reason: String| SolverError::InvalidSetting {
            name: "options",
            reason,
        };
        let k = CString::new(key).map_err(|_| bad(format!("option name `{key}` contains NUL")))?;
        let kp = k.as_ptr() as *mut c_char;
        // SAFETY: valid handle and NUL-terminated strings that Ipopt copies.
        let ok = unsafe {
            match val {
                IpoptValue::Int(i) => ffi::AddIpoptIntOption(self.0, kp, i),
                IpoptValue::Num(v) => ffi::AddIpoptNumOption(self.0, kp, v),
                IpoptValue::Str(s) => {
                    let v = CString::new(s)
                        .map_err(|_| bad(format!("value of `{key}` contains NUL")))?;
                    ffi::AddIpoptStrOption(self.0, kp, v.as_ptr() as *mut c_char)
                }
            }
        };
        if ok != 0 {
            Ok(())
        } else {
            Err(bad(format!("Ipopt rejected option `{key}`")))
        }
    }

    /// An option of [`crate::options::IPOPT`], already parsed, handed to
    /// Ipopt with its declared type.
    fn typed_option(
        &self,
        spec: &crate::options::Spec,
        val: &crate::options::Value,
    ) -> Result<(), SolverError> {
        use crate::options::Value;
        let v = match val {
            Value::Int(i) => IpoptValue::Int(c_int::try_from(*i).unwrap_or(c_int::MAX)),
            Value::Real(x) => IpoptValue::Num(*x),
            Value::Text(t) => IpoptValue::Str(t),
            Value::Bool(b) => IpoptValue::Str(if *b { "yes" } else { "no" }),
        };
        self.option(spec.name, v)
    }
}

/// Ipopt's `Invalid_Option` at solve time (every option was accepted when
/// set): the options ctp sets itself are valid for every build, so it is
/// one of the caller's, a value this Ipopt build cannot use (for example a
/// linear solver it was built without). The error names them.
fn invalid_option(given: &[(String, String)]) -> SolverError {
    let reason = match given {
        [] => "Ipopt reported Invalid_Option for the options ctp sets".to_string(),
        [(k, v)] => format!(
            "Ipopt option `{}` = `{}`: Ipopt reported Invalid_Option (a value this Ipopt build cannot use, e.g. a linear solver it was built without)",
            k.trim(),
            v.trim()
        ),
        many => format!(
            "Ipopt reported Invalid_Option for one of the options given ({}): a value this Ipopt build cannot use, e.g. a linear solver it was built without",
            many.iter()
                .map(|(k, v)| format!("`{}` = `{}`", k.trim(), v.trim()))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let name = match given {
        [(k, _)] => crate::options::IPOPT
            .iter()
            .find(|s| s.name == k.trim())
            .map_or("options", |s| s.name),
        _ => "options",
    };
    SolverError::InvalidSetting { name, reason }
}

fn to_c_index(v: usize, what: &str) -> Result<c_int, SolverError> {
    c_int::try_from(v).map_err(|_| {
        SolverError::InvalidProblem(format!("{what} = {v} exceeds Ipopt's index range"))
    })
}

fn ipopt_bound(v: f64, inf: f64) -> f64 {
    v.clamp(-inf, inf)
}

fn status_name(code: c_int) -> &'static str {
    use ffi::*;
    match code {
        SOLVE_SUCCEEDED => "Solve_Succeeded",
        SOLVED_TO_ACCEPTABLE_LEVEL => "Solved_To_Acceptable_Level",
        INFEASIBLE_PROBLEM_DETECTED => "Infeasible_Problem_Detected",
        SEARCH_DIRECTION_BECOMES_TOO_SMALL => "Search_Direction_Becomes_Too_Small",
        DIVERGING_ITERATES => "Diverging_Iterates",
        USER_REQUESTED_STOP => "User_Requested_Stop",
        FEASIBLE_POINT_FOUND => "Feasible_Point_Found",
        MAXIMUM_ITERATIONS_EXCEEDED => "Maximum_Iterations_Exceeded",
        RESTORATION_FAILED => "Restoration_Failed",
        ERROR_IN_STEP_COMPUTATION => "Error_In_Step_Computation",
        MAXIMUM_CPUTIME_EXCEEDED => "Maximum_CpuTime_Exceeded",
        NOT_ENOUGH_DEGREES_OF_FREEDOM => "Not_Enough_Degrees_Of_Freedom",
        INVALID_PROBLEM_DEFINITION => "Invalid_Problem_Definition",
        INVALID_OPTION => "Invalid_Option",
        INVALID_NUMBER_DETECTED => "Invalid_Number_Detected",
        UNRECOVERABLE_EXCEPTION => "Unrecoverable_Exception",
        NONIPOPT_EXCEPTION_THROWN => "NonIpopt_Exception_Thrown",
        INSUFFICIENT_MEMORY => "Insufficient_Memory",
        INTERNAL_ERROR => "Internal_Error",
        _ => "unknown return status",
    }
}

/// `∇f + J^T λ + z` in the infinity norm (`NaN` becomes `inf`).
fn kkt_residual(nlp: &dyn Nlp, x: &[f64], lambda: &[f64], z: &[f64]) -> f64 {
    let n = x.len();
    let mut r = vec![0.0; n];
    nlp.gradient(x, &mut r);
    let s = nlp.jacobian_structure();
    let mut vals = vec![0.0; s.nnz()];
    nlp.jacobian_values(x, &mut vals);
    for k in 0..s.nnz() {
        r[s.cols[k]] += lambda[s.rows[k]] * vals[k];
    }
    let mut worst: f64 = 0.0;
    for i in 0..n {
        let v = (r[i] + z[i]).abs();
        if v.is_nan() {
            return f64::INFINITY;
        }
        worst = worst.max(v);
    }
    worst
}

/// The arrays `IpoptSolve` reads and writes: the point, the constraint
/// values, the objective and the multipliers (Ipopt's split `z_L`, `z_U`).
struct Iterate {
    x: Vec<f64>,
    g: Vec<f64>,
    obj: f64,
    mult_g: Vec<f64>,
    z_l: Vec<f64>,
    z_u: Vec<f64>,
}

impl Iterate {
    /// The start: `nlp`'s initial point and `warm`'s multipliers (zero
    /// without), `z` split into `z_L = max(-z, 0)`, `z_U = max(z, 0)`.
    fn start(nlp: &dyn Nlp, warm: Option<&WarmStart>) -> Result<Self, SolverError> {
        let (n, m) = (nlp.num_vars(), nlp.num_cons());
        let mut it = Iterate {
            x: nlp.initial_point().to_vec(),
            g: vec![0.0; m],
            obj: f64::NAN,
            mult_g: vec![0.0; m],
            z_l: vec![0.0; n],
            z_u: vec![0.0; n],
        };
        if let Some(w) = warm {
            if w.lambda.len() != m || w.z.len() != n {
                return Err(SolverError::InvalidProblem(format!(
                    "warm start has {} constraint and {} bound multipliers, the problem {m} and {n}",
                    w.lambda.len(),
                    w.z.len()
                )));
            }
            it.mult_g.copy_from_slice(&w.lambda);
            for i in 0..n {
                it.z_l[i] = (-w.z[i]).max(0.0);
                it.z_u[i] = w.z[i].max(0.0);
            }
        }
        Ok(it)
    }
}

/// One `IpoptSolve` under the process-wide lock: create the problem (the
/// bounds clamped to `±bound_inf`), set ctp's options
/// ([`IpoptOptions::for_start`]) and then the caller's, solve from `it`.
/// Returns Ipopt's return code.
fn run_ipopt(
    ctx: &mut Ctx<'_>,
    it: &mut Iterate,
    ctp: &IpoptOptions,
    settings: &Settings,
    user_options: &[(&'static crate::options::Spec, crate::options::Value)],
    warm: bool,
) -> Result<c_int, SolverError> {
    let nlp = ctx.nlp;
    let (xl, xu) = nlp.var_bounds();
    let (gl, gu) = nlp.con_bounds();
    let bound =
        |v: &[f64]| -> Vec<f64> { v.iter().map(|&b| ipopt_bound(b, ctp.bound_inf)).collect() };
    let (mut x_l, mut x_u) = (bound(xl), bound(xu));
    let (mut g_l, mut g_u) = (bound(gl), bound(gu));
    let n_c = to_c_index(ctx.n, "number of variables")?;
    let m_c = to_c_index(ctx.m, "number of constraints")?;
    let nj = to_c_index(ctx.jac_rows.len(), "Jacobian nonzeros")?;
    let nh = to_c_index(ctx.hess_rows.len(), "Hessian nonzeros")?;

    let _guard = IPOPT_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let _keep = KeepFreedMemory::new();
    // SAFETY: the arrays are valid for the given sizes (Ipopt copies them).
    let raw = unsafe {
        ffi::CreateIpoptProblem(
            n_c,
            x_l.as_mut_ptr(),
            x_u.as_mut_ptr(),
            m_c,
            g_l.as_mut_ptr(),
            g_u.as_mut_ptr(),
            nj,
            nh,
            0,
            Some(eval_f),
            Some(eval_g),
            Some(eval_grad_f),
            Some(eval_jac_g),
            Some(eval_h),
        )
    };
    if raw.is_null() {
        return Err(SolverError::Internal {
            backend: "ipopt",
            reason: "CreateIpoptProblem returned NULL (inconsistent problem data?)".into(),
        });
    }
    let h = Handle(raw);
    for o in ctp.for_start(settings, warm) {
        h.option(o.name, o.value)?;
    }
    for (spec, v) in user_options {
        h.typed_option(spec, v)?;
    }
    // SAFETY: valid handle and callback.
    unsafe { ffi::SetIntermediateCallback(h.0, Some(intermediate)) };

    reset_scotch_random();
    // SAFETY: buffers have the sizes Ipopt expects; `ctx` outlives the
    // call and is only accessed through `user_data` during it.
    let code = unsafe {
        ffi::IpoptSolve(
            h.0,
            it.x.as_mut_ptr(),
            it.g.as_mut_ptr(),
            &mut it.obj,
            it.mult_g.as_mut_ptr(),
            it.z_l.as_mut_ptr(),
            it.z_u.as_mut_ptr(),
            ctx as *mut Ctx<'_> as *mut c_void,
        )
    };
    drop(h);
    Ok(code)
}

/// ctp's status for Ipopt's return `code` (a success with a violation
/// above `feasibility_tol` is not one), and a note for the message.
fn status_of(code: c_int, ctx: &Ctx<'_>, viol: f64, feasibility_tol: f64) -> (Status, String) {
    use ffi::*;
    let feasible = viol <= feasibility_tol;
    match code {
        SOLVE_SUCCEEDED | SOLVED_TO_ACCEPTABLE_LEVEL if feasible => {
            (Status::Converged, String::new())
        }
        SOLVE_SUCCEEDED | SOLVED_TO_ACCEPTABLE_LEVEL => (
            Status::Stalled,
            format!(" but the final violation {viol:.3e} exceeds feasibility_tol"),
        ),
        INFEASIBLE_PROBLEM_DETECTED => (Status::LocallyInfeasible, String::new()),
        MAXIMUM_ITERATIONS_EXCEEDED => (Status::IterationLimit, String::new()),
        MAXIMUM_CPUTIME_EXCEEDED => (Status::TimeLimit, String::new()),
        USER_REQUESTED_STOP if ctx.timed_out => (Status::TimeLimit, " (wall-time limit)".into()),
        USER_REQUESTED_STOP if ctx.over_budget.is_some() => (
            Status::EvaluationLimit,
            format!(
                " ({})",
                ctx.budget
                    .stop_message(ctx.over_budget.unwrap_or("objective"), &ctx.stats)
            ),
        ),
        INVALID_NUMBER_DETECTED => (Status::EvaluationError, String::new()),
        _ if ctx.nonfinite.is_some() => (
            Status::EvaluationError,
            format!(
                " after non-finite values in the {}",
                ctx.nonfinite.unwrap_or("functions")
            ),
        ),
        _ => (Status::Stalled, String::new()),
    }
}

impl Solver for Ipopt {
    fn name(&self) -> &'static str {
        "ipopt"
    }

    fn enforces_budget(&self) -> bool {
        true
    }

    fn check_settings(&self, settings: &Settings) -> Result<(), SolverError> {
        settings.validate()?;
        crate::options::parse("ipopt", &settings.options).map(|_| ())
    }

    /// Check, run Ipopt, and measure its final point on the original
    /// problem.
    fn solve(
        &self,
        nlp: &dyn Nlp,
        settings: &Settings,
        warm: Option<&WarmStart>,
    ) -> Result<Outcome, SolverError> {
        settings.validate()?;
        let user_options = crate::options::parse("ipopt", &settings.options)?;
        let start = Instant::now();
        let mut ctx = Ctx::new(nlp, settings, start)?;
        let warm = if settings.warm_start { warm } else { None };
        let mut it = Iterate::start(nlp, warm)?;
        let ctp = IpoptOptions::default();
        let code = run_ipopt(
            &mut ctx,
            &mut it,
            &ctp,
            settings,
            &user_options,
            warm.is_some(),
        )?;
        if let Some(p) = ctx.panic.take() {
            return Err(SolverError::Internal {
                backend: "ipopt",
                reason: p,
            });
        }
        if matches!(code, ffi::INVALID_OPTION) {
            return Err(invalid_option(&settings.options));
        }
        if matches!(code, ffi::INVALID_PROBLEM_DEFINITION) {
            return Err(SolverError::InvalidProblem(
                "Ipopt reported Invalid_Problem_Definition".into(),
            ));
        }

        // Our own evaluation of the final point on the original problem.
        let Iterate {
            x,
            mut g,
            mult_g,
            z_l,
            z_u,
            ..
        } = it;
        let t = Instant::now();
        let objective = nlp.objective(&x);
        nlp.constraints(&x, &mut g);
        let viol = if all_finite(&x) && objective.is_finite() {
            max_violation(nlp, &x, &g)
        } else {
            f64::INFINITY
        };
        let z: Vec<f64> = z_u.iter().zip(&z_l).map(|(u, l)| u - l).collect();
        let kkt = kkt_residual(nlp, &x, &mult_g, &z);
        ctx.stats.eval_time_s += t.elapsed().as_secs_f64();
        let (status, note) = status_of(code, &ctx, viol, settings.feasibility_tol);

        let total = start.elapsed().as_secs_f64();
        ctx.stats.total_time_s = total;
        ctx.stats.linalg_time_s = (total - ctx.stats.eval_time_s).max(0.0);
        Ok(Outcome {
            solver: "ipopt".into(),
            status,
            x,
            lambda: mult_g,
            z,
            objective,
            max_violation: viol,
            kkt_residual: kkt,
            iterations: ctx.last_iter,
            history: ctx.history,
            stats: ctx.stats,
            message: format!("Ipopt: {} ({code}){note}", status_name(code)),
            counters: Default::default(),
        })
    }
}
