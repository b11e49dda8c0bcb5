//! The Hessian of the Lagrangian, the Jacobian and the rows on two
//! threads, bit for bit what one thread computes.
//!
//! The rows and the Jacobian are simple: each row block writes only its own
//! rows and Jacobian entries, so the blocks are handed out in runs of
//! consecutive blocks, each with the slice of the output it writes.
//!
//! [`Problem::hessian_values`](crate::Nlp::hessian_values) adds every
//! block's weighted Hessian into the entries its variables share, in block
//! order (the objective's blocks, then the rows'). Blocks that share no
//! variable share no entry, so the blocks fall into *groups* — the
//! connected components of "shares a variable" — and each entry receives
//! the contributions of one group only, in the group's own order. A group
//! evaluated on another thread into a buffer of its own, starting from zero
//! as the sequential sum does, gives every one of its entries exactly the
//! sequential value; which thread evaluates which group does not matter.
//!
//! The groups are taken from the longest prefix of the block order in which
//! no block joins two groups (in ctp's transcription: every vehicle's own
//! terms, then the first pairwise row couples two vehicles). The blocks from
//! the first joining one on (the *tail*) are evaluated afterwards on the
//! calling thread, in order, on top of the groups' sums: every entry then
//! sees the same additions in the same order as in one pass.
//!
//! The second thread is a helper that each [`Problem`] starts the first
//! time an evaluation is large enough, and that waits for work between
//! evaluations. An evaluation hands it the work (a copy of the point and
//! the multipliers) and starts on it at once; both take items (groups, runs
//! of row blocks) in turn until none are left, and the calling thread then
//! waits only for the items the helper took. A helper that a loaded
//! machine does not schedule in time takes nothing, and the calling thread
//! does all the work as it would alone.

use super::{with_scratch, ConBlock, ObjBlock, Problem};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::{Arc, Mutex, OnceLock};

/// Hessian entries (summed over the groups' blocks) below which one thread
/// is faster than two.
const MIN_ENTRIES: usize = 8_000;
/// Jacobian entries below which one thread evaluates the Jacobian.
const MIN_JACOBIAN: usize = 10_000;
/// Row blocks below which one thread evaluates the rows.
const MIN_ROW_BLOCKS: usize = 500;
/// Runs of row blocks the rows and the Jacobian are handed out in.
const RUNS: usize = 16;

/// What the evaluations read, shared with the helper thread.
pub(super) struct Shared {
    pub(super) obj: Vec<ObjBlock>,
    pub(super) cons: Vec<ConBlock>,
    pub(super) max_vars: usize,
    pub(super) max_out: usize,
    /// Rows, Jacobian entries and Hessian entries.
    pub(super) sizes: [usize; 3],
    pub(super) plan: HessPlan,
    /// The runs of row blocks (first block of each; the last ends at the
    /// end).
    runs: Vec<usize>,
}

impl Shared {
    /// The blocks with their Hessian plan and runs.
    pub(super) fn new(
        obj: Vec<ObjBlock>,
        cons: Vec<ConBlock>,
        n: usize,
        max: [usize; 2],
        sizes: [usize; 3],
    ) -> Self {
        let blocks: Vec<(&[usize], usize)> = obj
            .iter()
            .map(|b| (b.kernel.vars(), b.hess_map.len()))
            .chain(cons.iter().map(|b| (b.kernel.vars(), b.hess_map.len())))
            .collect();
        let plan = HessPlan::new(n, &blocks);
        drop(blocks);
        let runs = if cons.len() >= 2 * RUNS {
            (0..RUNS).map(|r| r * cons.len() / RUNS).collect()
        } else {
            Vec::new()
        };
        Shared {
            obj,
            cons,
            max_vars: max[0],
            max_out: max[1],
            sizes,
            plan,
            runs,
        }
    }

    /// Blocks `lo..hi` of run `r`.
    fn run(&self, r: usize) -> std::ops::Range<usize> {
        let hi = self.runs.get(r + 1).copied().unwrap_or(self.cons.len());
        self.runs[r]..hi
    }

    /// Where run `r` writes in the rows (`jac` false) or the Jacobian.
    fn run_span(&self, r: usize, jac: bool) -> std::ops::Range<usize> {
        let at = |b: Option<&ConBlock>, end: usize| match b {
            Some(b) if jac => b.jac0,
            Some(b) => b.row0,
            None => end,
        };
        let end = self.sizes[jac as usize];
        let blocks = self.run(r);
        at(self.cons.get(blocks.start), end)..at(self.cons.get(blocks.end), end)
    }

    /// Evaluate run `r` of the rows or the Jacobian into `out`, which
    /// starts at the run's first entry.
    fn eval_run(&self, r: usize, jac: bool, x: &[f64], out: &mut [f64]) {
        let base = self.run_span(r, jac).start;
        let blocks = &self.cons[self.run(r)];
        if !jac {
            for b in blocks {
                let (i, m) = (b.row0 - base, b.kernel.outputs());
                b.kernel.value(x, &mut out[i..i + m]);
            }
            return;
        }
        with_scratch(self.max_out, |rows| {
            for b in blocks {
                let m = b.kernel.outputs();
                let (i, len) = (b.jac0 - base, m * b.kernel.vars().len());
                b.kernel.jacobian(x, &mut rows[..m], &mut out[i..i + len]);
            }
        })
    }

    /// Add block `r`'s weighted Hessian (weight `sigma` for an objective
    /// block, its rows' `lambda` for a row block) into `acc`, as the
    /// sequential evaluation does; `h` is scratch of the largest block.
    pub(super) fn hess_block(
        &self,
        r: usize,
        (x, sigma, lambda): (&[f64], f64, &[f64]),
        h: &mut [f64],
        acc: &mut [f64],
    ) {
        let n_obj = self.obj.len();
        let sw = [sigma];
        let (kernel, map, w) = if r < n_obj {
            if sigma == 0.0 {
                return;
            }
            let b = &self.obj[r];
            (&*b.kernel, &b.hess_map, &sw[..])
        } else {
            let b = &self.cons[r - n_obj];
            let w = &lambda[b.row0..b.row0 + b.kernel.outputs()];
            if w.iter().all(|&l| l == 0.0) {
                return;
            }
            (&*b.kernel, &b.hess_map, w)
        };
        if map.is_empty() {
            return;
        }
        let len = map.len();
        h[..len].fill(0.0);
        kernel.hessian_add(x, w, &mut h[..len]);
        for (k, &p) in map.iter().enumerate() {
            acc[p] += h[k];
        }
    }

    /// Evaluate group `g` of the Hessian plan into `acc`.
    fn hess_group(&self, g: usize, at: (&[f64], f64, &[f64]), h: &mut [f64], acc: &mut [f64]) {
        for &r in &self.plan.groups[g] {
            self.hess_block(r, at, h, acc);
        }
    }

    fn block_map(&self, r: usize) -> &[usize] {
        let n_obj = self.obj.len();
        if r < n_obj {
            &self.obj[r].hess_map
        } else {
            &self.cons[r - n_obj].hess_map
        }
    }

    fn tri(&self) -> usize {
        self.max_vars * (self.max_vars + 1) / 2
    }
}

/// What an evaluation hands the helper.
enum Work {
    /// Runs of the rows (`false`) or of the Jacobian (`true`).
    Runs(bool),
    /// Groups of the Hessian, with `sigma` and `lambda`.
    Hessian(f64, Vec<f64>),
}

/// One evaluation's work for the helper.
struct Job {
    work: Work,
    x: Vec<f64>,
    items: usize,
    /// The next item to take (both threads take from it).
    next: Arc<AtomicUsize>,
    reply: Sender<Done>,
}

/// What the helper computed: per item taken, its values.
struct Done(Vec<(usize, Vec<f64>)>);

/// The helper thread of one problem: it waits for jobs and ends when the
/// problem (the sender) is dropped.
pub(super) struct Helper {
    jobs: Mutex<Sender<Job>>,
}

impl Helper {
    /// Start the helper of `sh` (`None` when no thread can be started).
    fn start(sh: &Arc<Shared>) -> Option<Helper> {
        let (tx, rx) = channel::<Job>();
        let sh = Arc::clone(sh);
        std::thread::Builder::new()
            .name("ctp-eval".into())
            .spawn(move || serve(&sh, rx))
            .ok()?;
        Some(Helper {
            jobs: Mutex::new(tx),
        })
    }
}

/// The helper's loop: take items of each job until none are left, and send
/// back the values of those it took.
fn serve(sh: &Shared, rx: Receiver<Job>) {
    while let Ok(job) = rx.recv() {
        let mut done = Vec::new();
        with_scratch(sh.tri(), |h| loop {
            let i = job.next.fetch_add(1, Ordering::Relaxed);
            if i >= job.items {
                break;
            }
            let vals = match &job.work {
                Work::Runs(jac) => {
                    let mut v = vec![0.0; sh.run_span(i, *jac).len()];
                    sh.eval_run(i, *jac, &job.x, &mut v);
                    v
                }
                Work::Hessian(sigma, lambda) => {
                    let mut v = vec![0.0; sh.sizes[2]];
                    sh.hess_group(i, (&job.x, *sigma, lambda), h, &mut v);
                    v
                }
            };
            done.push((i, vals));
        });
        if !done.is_empty() {
            let _ = job.reply.send(Done(done));
        }
    }
}

/// How the blocks split for [`Problem::hessian_values`]: blocks are numbered
/// objective first (`i`), then rows (`objective blocks + i`).
#[derive(Debug, Default)]
pub(crate) struct HessPlan {
    /// The groups, each in block order; no two share a variable.
    groups: Vec<Vec<usize>>,
    /// First block evaluated after the groups, in order, on one thread.
    tail: usize,
    /// Hessian entries of the groups' blocks (the work split).
    entries: usize,
}

impl HessPlan {
    /// The plan for blocks `(variables, Hessian entries)` in evaluation
    /// order over `n` variables (a block without entries is skipped by the
    /// evaluation and belongs to no group).
    pub(crate) fn new(n: usize, blocks: &[(&[usize], usize)]) -> Self {
        fn root(parent: &mut [usize], mut v: usize) -> usize {
            while parent[v] != v {
                parent[v] = parent[parent[v]];
                v = parent[v];
            }
            v
        }
        let mut parent: Vec<usize> = (0..n).collect();
        // a component that holds a block already
        let mut used = vec![false; n];
        let mut prefix = Vec::new();
        let mut tail = blocks.len();
        let mut entries = 0;
        for (b, &(vars, len)) in blocks.iter().enumerate() {
            if len == 0 || vars.is_empty() {
                continue;
            }
            let mut roots: Vec<usize> = vars.iter().map(|&v| root(&mut parent, v)).collect();
            roots.sort_unstable();
            roots.dedup();
            if roots.iter().filter(|&&r| used[r]).count() > 1 {
                tail = b;
                break;
            }
            let r0 = roots[0];
            for &r in &roots[1..] {
                parent[r] = r0;
            }
            used[r0] = true;
            prefix.push(b);
            entries += len;
        }
        // the groups in order of their first block, each in block order
        let mut group_of = vec![usize::MAX; n];
        let mut groups: Vec<Vec<usize>> = Vec::new();
        for b in prefix {
            let r = root(&mut parent, blocks[b].0[0]);
            if group_of[r] == usize::MAX {
                group_of[r] = groups.len();
                groups.push(Vec::new());
            }
            groups[group_of[r]].push(b);
        }
        HessPlan {
            groups,
            tail,
            entries,
        }
    }
}

/// Whether a second thread can run beside this one: the machine has two
/// and the environment does not say `CTP_THREADS=1` (what `ctp suite` sets
/// for its single-threaded runs).
fn two_threads() -> bool {
    static N: OnceLock<bool> = OnceLock::new();
    *N.get_or_init(|| {
        std::env::var("CTP_THREADS").map_or(true, |v| v.trim() != "1")
            && std::thread::available_parallelism().is_ok_and(|n| n.get() >= 2)
    })
}

impl Problem {
    /// Hand `work` of `items` items to the helper (started on first use)
    /// and take items on this thread with `item` until none are left; then
    /// the items the helper took, with their values, which this thread
    /// computed instead with `item` if the helper failed. Without a helper,
    /// `item` takes them all.
    fn share(
        &self,
        work: Work,
        x: &[f64],
        items: usize,
        mut item: impl FnMut(usize),
    ) -> Vec<(usize, Vec<f64>)> {
        let helper = self.helper.get_or_init(|| Helper::start(&self.sh)).as_ref();
        let next = Arc::new(AtomicUsize::new(0));
        let (reply, answers) = channel();
        let posted = helper.is_some_and(|h| {
            let job = Job {
                work,
                x: x.to_vec(),
                items,
                next: Arc::clone(&next),
                reply,
            };
            h.jobs
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .send(job)
                .is_ok()
        });
        let mut mine = vec![false; items];
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            if i >= items {
                break;
            }
            item(i);
            mine[i] = true;
        }
        if !posted || mine.iter().all(|&m| m) {
            return Vec::new();
        }
        match answers.recv() {
            Ok(Done(done)) => done,
            Err(_) => {
                // the helper failed (a kernel panicked there): its items
                // here, where the panic shows
                for (i, _) in mine.iter().enumerate().filter(|(_, m)| !**m) {
                    item(i);
                }
                Vec::new()
            }
        }
    }

    /// Whether the Hessian is worth two threads: the plan has two groups
    /// or more, with enough work in them, and the machine two threads.
    pub(super) fn hessian_split(&self) -> bool {
        self.sh.plan.groups.len() >= 2 && self.sh.plan.entries >= MIN_ENTRIES && two_threads()
    }

    /// Whether the rows, and the Jacobian, are worth two threads.
    pub(super) fn rows_split(&self) -> (bool, bool) {
        let two = two_threads() && !self.sh.runs.is_empty();
        (
            two && self.sh.cons.len() >= MIN_ROW_BLOCKS,
            two && self.sh.sizes[1] >= MIN_JACOBIAN,
        )
    }

    /// The Hessian of the Lagrangian into `vals` (zeroed by the caller):
    /// with `split` the groups on two threads (when the plan has two or
    /// more), then the tail; else every block in order on this one.
    pub(super) fn hessian_into(
        &self,
        x: &[f64],
        sigma: f64,
        lambda: &[f64],
        vals: &mut [f64],
        split: bool,
    ) {
        let sh = &*self.sh;
        let total = sh.obj.len() + sh.cons.len();
        let at = (x, sigma, lambda);
        let groups = sh.plan.groups.len();
        if !split || groups < 2 {
            with_scratch(sh.tri(), |h| {
                for r in 0..total {
                    sh.hess_block(r, at, h, vals);
                }
            });
            return;
        }
        let work = Work::Hessian(sigma, lambda.to_vec());
        let theirs = with_scratch(sh.tri(), |h| {
            self.share(work, x, groups, |g| sh.hess_group(g, at, h, vals))
        });
        for (g, buf) in theirs {
            for &r in &sh.plan.groups[g] {
                for &p in sh.block_map(r) {
                    vals[p] = buf[p];
                }
            }
        }
        with_scratch(sh.tri(), |h| {
            for r in sh.plan.tail.min(total)..total {
                sh.hess_block(r, at, h, vals);
            }
        });
    }

    /// The rows (`jac` false) or the Jacobian values into `out`, with
    /// `split` in runs on two threads.
    pub(super) fn rows_into(&self, x: &[f64], out: &mut [f64], jac: bool, split: bool) {
        let sh = &*self.sh;
        if !split || sh.runs.is_empty() {
            sequential(sh, x, out, jac);
            return;
        }
        let theirs = self.share(Work::Runs(jac), x, sh.runs.len(), |r| {
            let span = sh.run_span(r, jac);
            sh.eval_run(r, jac, x, &mut out[span]);
        });
        for (r, v) in theirs {
            out[sh.run_span(r, jac)].copy_from_slice(&v);
        }
    }
}

/// Every row block in order into `out` (rows or Jacobian).
fn sequential(sh: &Shared, x: &[f64], out: &mut [f64], jac: bool) {
    if !jac {
        for b in &sh.cons {
            let m = b.kernel.outputs();
            b.kernel.value(x, &mut out[b.row0..b.row0 + m]);
        }
        return;
    }
    with_scratch(sh.max_out, |rows| {
        for b in &sh.cons {
            let m = b.kernel.outputs();
            let len = m * b.kernel.vars().len();
            b.kernel
                .jacobian(x, &mut rows[..m], &mut out[b.jac0..b.jac0 + len]);
        }
    })
}

#[cfg(test)]
mod tests {
    use crate::term::{Out, Scalar, Term};
    use crate::{Nlp, ProblemBuilder, RowSpec, VarSpec};

    /// Two rows of three variables, curved in each.
    struct Curved(f64);
    impl Term<3> for Curved {
        fn outputs(&self) -> usize {
            2
        }
        fn eval<S: Scalar>(&self, x: &[S; 3], out: &mut Out<'_, S>) {
            out.set(0, (x[0] * x[1] * self.0).sin() + x[2] * x[2] * x[0]);
            out.set(1, (x[1] - x[2] * self.0).exp() * x[0]);
        }
    }
    struct Cost;
    impl Term<2> for Cost {
        fn outputs(&self) -> usize {
            1
        }
        fn eval<S: Scalar>(&self, x: &[S; 2], out: &mut Out<'_, S>) {
            out.set(0, x[0] * x[0] * x[1] + (x[1] * 0.3).cos());
        }
    }

    /// Three chains of variables (no block shares a variable with another
    /// chain's), overlapping within each chain, objective terms on each, and
    /// rows coupling the chains at the end (the tail), then more chain rows.
    fn problem() -> crate::Problem {
        let mut b = ProblemBuilder::new();
        let per = 12;
        for c in 0..3 {
            for i in 0..per {
                b.add_var(VarSpec {
                    name: format!("x{c}_{i}"),
                    lo: -10.0,
                    hi: 10.0,
                    start: 0.1 * (i + 1) as f64 - 0.2 * c as f64,
                });
            }
        }
        let v = |c: usize, i: usize| c * per + i;
        for c in 0..3 {
            b.add_objective(format!("J{c}"), Cost, [v(c, 0), v(c, 5)]);
        }
        let rows = |n: &str| {
            vec![
                RowSpec::le(format!("{n}a"), 1.0),
                RowSpec::le(format!("{n}b"), 1.0),
            ]
        };
        for c in 0..3 {
            for i in 0..per - 2 {
                let n = format!("g{c}_{i}");
                b.add_constraint(
                    &n,
                    Curved(1.0 + i as f64),
                    [v(c, i), v(c, i + 1), v(c, i + 2)],
                    rows(&n),
                );
            }
        }
        b.add_constraint(
            "pair01",
            Curved(0.7),
            [v(0, 3), v(1, 4), v(0, 4)],
            rows("pair01"),
        );
        b.add_constraint(
            "late2",
            Curved(1.3),
            [v(2, 1), v(2, 2), v(2, 9)],
            rows("late2"),
        );
        b.add_constraint(
            "pair12",
            Curved(0.4),
            [v(1, 7), v(2, 7), v(2, 8)],
            rows("pair12"),
        );
        b.build().unwrap()
    }

    #[test]
    fn the_groups_are_the_chains_and_the_tail_starts_at_the_first_coupling_row() {
        let p = problem();
        let plan = &p.sh.plan;
        assert_eq!(plan.groups.len(), 3);
        // 3 objective blocks and 30 chain rows before `pair01`
        assert_eq!(plan.tail, 3 + 30);
        for (c, g) in plan.groups.iter().enumerate() {
            assert_eq!(g[0], c, "the group starts with its objective block");
            assert_eq!(g.len(), 1 + 10);
        }
    }

    #[test]
    fn two_threads_give_the_sequential_hessian_bit_for_bit() {
        let p = problem();
        let x: Vec<f64> = (0..p.num_vars())
            .map(|i| 0.3 + 0.05 * (i % 7) as f64)
            .collect();
        let nnz = p.hessian_structure().nnz();
        for (sigma, zero_every) in [(1.0, 0), (0.0, 3), (2.5, 2)] {
            let lambda: Vec<f64> = (0..p.num_cons())
                .map(|i| {
                    if zero_every > 0 && i % zero_every == 0 {
                        0.0
                    } else {
                        0.5 - 0.1 * (i % 5) as f64
                    }
                })
                .collect();
            let (mut seq, mut par) = (vec![0.0; nnz], vec![0.0; nnz]);
            p.hessian_into(&x, sigma, &lambda, &mut seq, false);
            p.hessian_into(&x, sigma, &lambda, &mut par, true);
            assert_eq!(bits(&seq), bits(&par), "sigma {sigma}");
            assert!(seq.iter().any(|&e| e != 0.0));
        }
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|e| e.to_bits()).collect()
    }

    #[test]
    fn two_threads_give_the_sequential_rows_and_jacobian() {
        let p = problem();
        let x: Vec<f64> = (0..p.num_vars())
            .map(|i| 0.2 + 0.03 * (i % 11) as f64)
            .collect();
        let (mut g1, mut g2) = (vec![0.0; p.num_cons()], vec![0.0; p.num_cons()]);
        p.rows_into(&x, &mut g1, false, false);
        p.rows_into(&x, &mut g2, false, true);
        assert_eq!(bits(&g1), bits(&g2));
        let nnz = p.jacobian_structure().nnz();
        let (mut j1, mut j2) = (vec![0.0; nnz], vec![0.0; nnz]);
        p.rows_into(&x, &mut j1, true, false);
        p.rows_into(&x, &mut j2, true, true);
        assert_eq!(bits(&j1), bits(&j2));
        assert!(g1.iter().all(|v| v.is_finite() && *v != 0.0));
    }
}
