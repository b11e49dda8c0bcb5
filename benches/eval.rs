//! One evaluation of objective + constraints + Jacobian + Hessian of the
//! Lagrangian, and the model build, for both scenarios at N_c = 100, m = 20.
//! Prints the problem sizes first.

use criterion::{criterion_group, criterion_main, Criterion};
use ctp::autodiff::Nlp;
use ctp::model::scenario::Scenario;
use ctp::pipeline::{problem4, SolveOptions};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    for name in ["scenario1", "scenario2"] {
        let sc = Scenario::load(format!("scenarios/{name}.json")).unwrap();
        let opts = SolveOptions {
            collocation: Some(100),
            control_points: Some(20),
            ..Default::default()
        };
        let p4 = problem4(&sc, &opts).unwrap();
        let start = p4.initial_guess();
        let nlp = p4.build(&start).unwrap();
        let (n, m) = (nlp.num_vars(), nlp.num_cons());
        let jn = nlp.jacobian_structure().nnz();
        let hn = nlp.hessian_structure().nnz();
        println!("{name}: {n} variables, {m} constraints, {jn} Jacobian nonzeros, {hn} Hessian nonzeros (lower)");
        let x = nlp.initial_point().to_vec();
        let lambda: Vec<f64> = (0..m).map(|i| 1.0 + (i % 7) as f64).collect();
        let mut g = vec![0.0; n];
        let mut cval = vec![0.0; m];
        let mut jv = vec![0.0; jn];
        let mut hv = vec![0.0; hn];
        c.bench_function(&format!("{name}/build"), |b| {
            b.iter(|| black_box(p4.build(&start).unwrap()))
        });
        c.bench_function(&format!("{name}/objective+gradient"), |b| {
            b.iter(|| {
                nlp.gradient(&x, &mut g);
                black_box(nlp.objective(&x))
            })
        });
        c.bench_function(&format!("{name}/constraints"), |b| {
            b.iter(|| nlp.constraints(&x, black_box(&mut cval)))
        });
        c.bench_function(&format!("{name}/jacobian"), |b| {
            b.iter(|| nlp.jacobian_values(&x, black_box(&mut jv)))
        });
        c.bench_function(&format!("{name}/hessian"), |b| {
            b.iter(|| nlp.hessian_values(&x, 1.0, &lambda, black_box(&mut hv)))
        });
        c.bench_function(&format!("{name}/all four"), |b| {
            b.iter(|| {
                let f = nlp.objective(&x);
                nlp.gradient(&x, &mut g);
                nlp.constraints(&x, &mut cval);
                nlp.jacobian_values(&x, &mut jv);
                nlp.hessian_values(&x, 1.0, &lambda, &mut hv);
                black_box(f)
            })
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
