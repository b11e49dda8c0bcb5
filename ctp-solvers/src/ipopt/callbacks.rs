//! The callbacks Ipopt calls through its C interface, and the state they
//! share through `user_data` ([`Ctx`]): each evaluates the [`Nlp`], counts
//! and times the evaluation, and says whether the values are finite;
//! panics are caught here and never unwound across the FFI.

use super::to_c_index;
use crate::api::*;
use crate::eval::all_finite;
use ctp_autodiff::Nlp;
use std::ffi::{c_int, c_void};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

/// State shared with the callbacks through `user_data`.
pub(super) struct Ctx<'a> {
    pub(super) nlp: &'a dyn Nlp,
    pub(super) n: usize,
    pub(super) m: usize,
    pub(super) jac_rows: Vec<c_int>,
    pub(super) jac_cols: Vec<c_int>,
    pub(super) hess_rows: Vec<c_int>,
    pub(super) hess_cols: Vec<c_int>,
    pub(super) stats: EvalStats,
    pub(super) history: Vec<IterRecord>,
    pub(super) start: Instant,
    pub(super) time_limit_s: f64,
    pub(super) timed_out: bool,
    pub(super) budget: crate::api::EvalBudget,
    /// The kind of the evaluation budget used up (Ipopt was asked to stop).
    pub(super) over_budget: Option<&'static str>,
    pub(super) nonfinite: Option<&'static str>,
    pub(super) panic: Option<String>,
    pub(super) last_iter: usize,
}

fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic payload".to_string()
    }
}

/// Run `f` on the context behind `ud`, catching panics. `f` returns whether
/// its results are finite; `what` names the callback for messages.
///
/// # Safety
/// `ud` must be the `*mut Ctx` passed to `IpoptSolve`.
unsafe fn guarded(
    ud: *mut c_void,
    what: &'static str,
    f: impl FnOnce(&mut Ctx<'_>) -> bool,
) -> c_int {
    let ctx = &mut *(ud as *mut Ctx<'_>);
    if ctx.panic.is_some() {
        return 0;
    }
    let r = catch_unwind(AssertUnwindSafe(|| f(&mut *ctx)));
    match r {
        Ok(true) => 1,
        Ok(false) => {
            ctx.nonfinite.get_or_insert(what);
            0
        }
        Err(p) => {
            ctx.panic = Some(format!("panic in {what}: {}", panic_message(&*p)));
            0
        }
    }
}

/// A slice from an FFI pointer; empty for `len == 0` or a null pointer.
///
/// # Safety
/// A non-null `p` must point to `len` valid numbers.
unsafe fn slice<'a>(p: *const f64, len: usize) -> &'a [f64] {
    if len == 0 || p.is_null() {
        &[]
    } else {
        std::slice::from_raw_parts(p, len)
    }
}

/// # Safety
/// As [`slice`], and no other reference to the memory may exist.
unsafe fn slice_mut<'a>(p: *mut f64, len: usize) -> &'a mut [f64] {
    if len == 0 || p.is_null() {
        &mut []
    } else {
        std::slice::from_raw_parts_mut(p, len)
    }
}

pub(super) unsafe extern "C" fn eval_f(
    n: c_int,
    x: *mut f64,
    _new_x: c_int,
    obj: *mut f64,
    ud: *mut c_void,
) -> c_int {
    guarded(ud, "objective", |ctx| {
        let x = slice(x, n as usize);
        let t = Instant::now();
        let f = ctx.nlp.objective(x);
        ctx.stats.eval_time_s += t.elapsed().as_secs_f64();
        ctx.stats.objective += 1;
        *obj = f;
        f.is_finite()
    })
}

pub(super) unsafe extern "C" fn eval_grad_f(
    n: c_int,
    x: *mut f64,
    _new_x: c_int,
    grad: *mut f64,
    ud: *mut c_void,
) -> c_int {
    guarded(ud, "gradient", |ctx| {
        let x = slice(x, n as usize);
        let grad = slice_mut(grad, ctx.n);
        let t = Instant::now();
        ctx.nlp.gradient(x, grad);
        ctx.stats.eval_time_s += t.elapsed().as_secs_f64();
        ctx.stats.gradient += 1;
        all_finite(grad)
    })
}

pub(super) unsafe extern "C" fn eval_g(
    n: c_int,
    x: *mut f64,
    _new_x: c_int,
    _m: c_int,
    g: *mut f64,
    ud: *mut c_void,
) -> c_int {
    guarded(ud, "constraints", |ctx| {
        let x = slice(x, n as usize);
        let g = slice_mut(g, ctx.m);
        let t = Instant::now();
        ctx.nlp.constraints(x, g);
        ctx.stats.eval_time_s += t.elapsed().as_secs_f64();
        ctx.stats.constraints += 1;
        all_finite(g)
    })
}

pub(super) unsafe extern "C" fn eval_jac_g(
    n: c_int,
    x: *mut f64,
    _new_x: c_int,
    _m: c_int,
    nele: c_int,
    i_row: *mut c_int,
    j_col: *mut c_int,
    values: *mut f64,
    ud: *mut c_void,
) -> c_int {
    guarded(ud, "jacobian", |ctx| {
        let nele = nele as usize;
        if values.is_null() {
            if nele > 0 {
                std::slice::from_raw_parts_mut(i_row, nele).copy_from_slice(&ctx.jac_rows);
                std::slice::from_raw_parts_mut(j_col, nele).copy_from_slice(&ctx.jac_cols);
            }
            return true;
        }
        let x = slice(x, n as usize);
        let vals = slice_mut(values, nele);
        let t = Instant::now();
        ctx.nlp.jacobian_values(x, vals);
        ctx.stats.eval_time_s += t.elapsed().as_secs_f64();
        ctx.stats.jacobian += 1;
        all_finite(vals)
    })
}

pub(super) unsafe extern "C" fn eval_h(
    n: c_int,
    x: *mut f64,
    _new_x: c_int,
    obj_factor: f64,
    m: c_int,
    lambda: *mut f64,
    _new_lambda: c_int,
    nele: c_int,
    i_row: *mut c_int,
    j_col: *mut c_int,
    values: *mut f64,
    ud: *mut c_void,
) -> c_int {
    guarded(ud, "hessian", |ctx| {
        let nele = nele as usize;
        if values.is_null() {
            if nele > 0 {
                std::slice::from_raw_parts_mut(i_row, nele).copy_from_slice(&ctx.hess_rows);
                std::slice::from_raw_parts_mut(j_col, nele).copy_from_slice(&ctx.hess_cols);
            }
            return true;
        }
        let x = slice(x, n as usize);
        let lambda = slice(lambda, m as usize);
        let vals = slice_mut(values, nele);
        let t = Instant::now();
        ctx.nlp.hessian_values(x, obj_factor, lambda, vals);
        ctx.stats.eval_time_s += t.elapsed().as_secs_f64();
        ctx.stats.hessian += 1;
        all_finite(vals)
    })
}

pub(super) unsafe extern "C" fn intermediate(
    _alg_mod: c_int,
    iter_count: c_int,
    obj_value: f64,
    inf_pr: f64,
    inf_du: f64,
    mu: f64,
    _d_norm: f64,
    _regularization_size: f64,
    _alpha_du: f64,
    alpha_pr: f64,
    _ls_trials: c_int,
    ud: *mut c_void,
) -> c_int {
    let r = guarded(ud, "intermediate callback", |ctx| {
        let elapsed = ctx.start.elapsed().as_secs_f64();
        let iter = iter_count.max(0) as usize;
        ctx.last_iter = iter;
        ctx.history.push(IterRecord {
            iter,
            objective: obj_value,
            primal_infeasibility: inf_pr,
            dual_infeasibility: inf_du,
            step_length: if iter == 0 { 0.0 } else { alpha_pr },
            penalty: mu,
            elapsed_s: elapsed,
        });
        if elapsed > ctx.time_limit_s {
            ctx.timed_out = true;
        }
        ctx.over_budget = ctx.budget.reached(&ctx.stats);
        true
    });
    // Returning false asks Ipopt to stop (User_Requested_Stop).
    let ctx = &*(ud as *const Ctx<'_>);
    if r == 0 || ctx.timed_out || ctx.over_budget.is_some() || ctx.panic.is_some() {
        0
    } else {
        1
    }
}

impl<'a> Ctx<'a> {
    /// The callbacks' state for `nlp` (sizes, index arrays in Ipopt's
    /// integer type); an error when the problem's sizes do not match or do
    /// not fit Ipopt's indices.
    pub(super) fn new(
        nlp: &'a dyn Nlp,
        settings: &Settings,
        start: Instant,
    ) -> Result<Self, SolverError> {
        let n = nlp.num_vars();
        let m = nlp.num_cons();
        let (xl, xu) = nlp.var_bounds();
        let (gl, gu) = nlp.con_bounds();
        let x0 = nlp.initial_point();
        if xl.len() != n || xu.len() != n || x0.len() != n || gl.len() != m || gu.len() != m {
            return Err(SolverError::InvalidProblem(
                "bound / initial point lengths do not match the problem size".into(),
            ));
        }
        let jac = nlp.jacobian_structure();
        let hess = nlp.hessian_structure();
        let conv = |v: &[usize], what: &str| -> Result<Vec<c_int>, SolverError> {
            v.iter().map(|&i| to_c_index(i, what)).collect()
        };
        let ctx = Ctx {
            nlp,
            n,
            m,
            jac_rows: conv(&jac.rows, "Jacobian row")?,
            jac_cols: conv(&jac.cols, "Jacobian column")?,
            hess_rows: conv(&hess.rows, "Hessian row")?,
            hess_cols: conv(&hess.cols, "Hessian column")?,
            stats: EvalStats::default(),
            history: Vec::new(),
            start,
            time_limit_s: settings.time_limit_s,
            timed_out: false,
            budget: settings.budget.clone(),
            over_budget: None,
            nonfinite: None,
            panic: None,
            last_iter: 0,
        };
        if hess.rows.iter().zip(&hess.cols).any(|(r, c)| r < c) {
            return Err(SolverError::InvalidProblem(
                "Hessian structure must be lower triangular (row >= col)".into(),
            ));
        }
        Ok(ctx)
    }
}
