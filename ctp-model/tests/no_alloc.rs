//! Evaluating the NLP allocates nothing (after the first call).

use ctp_autodiff::Nlp;
use ctp_model::scenario::Scenario;
use ctp_model::{Mission, Problem1};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static A: Counting = Counting;

#[test]
fn evaluations_do_not_allocate() {
    let path = format!("{}/../scenarios/scenario2.json", env!("CARGO_MANIFEST_DIR"));
    let mission = Mission::from_scenario(&Scenario::load(path).unwrap());
    let d = mission.discretization.clone();
    let mut p4 = Problem1::new(mission)
        .to_virtual_time()
        .to_flat_outputs()
        .discretize(d)
        .unwrap();
    // keep every collision row so that the 32-variable terms are exercised too
    p4.separation_margin = f64::INFINITY;
    let nlp = p4.build(&p4.initial_guess()).unwrap();
    let (n, m) = (nlp.num_vars(), nlp.num_cons());
    let x = nlp.initial_point().to_vec();
    let lambda = vec![0.5; m];
    let mut g = vec![0.0; n];
    let mut c = vec![0.0; m];
    let mut j = vec![0.0; nlp.jacobian_structure().nnz()];
    let mut h = vec![0.0; nlp.hessian_structure().nnz()];
    let mut eval = |f: &mut f64| {
        *f += nlp.objective(&x);
        nlp.gradient(&x, &mut g);
        nlp.constraints(&x, &mut c);
        nlp.jacobian_values(&x, &mut j);
        nlp.hessian_values(&x, 1.0, &lambda, &mut h);
    };
    let mut f = 0.0;
    eval(&mut f);
    let before = ALLOCS.load(Ordering::SeqCst);
    eval(&mut f);
    let after = ALLOCS.load(Ordering::SeqCst);
    assert!(f.is_finite());
    assert_eq!(
        after - before,
        0,
        "an evaluation allocated {} times",
        after - before
    );
}
