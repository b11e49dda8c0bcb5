//! The warm start of the dual active-set method of [`super`]: the guessed
//! active set added at once by a blocked QR update of `J`, then negative
//! multipliers dropped until the iterate is the minimizer on its active
//! face, the method's invariant (Goldfarb and Idnani 1983).

use super::*;

/// The warm start of [`super::solve`]: after the equalities, make the guessed
/// inequalities `warm` active all at once ([`add_block`]; skipping those
/// that no longer exist, repeat, are already active or are nearly
/// dependent on the active set), then drop the one with the most negative
/// multiplier and recompute the minimizer on the face of the rest, until no
/// multiplier is negative: the invariant of the method (the minimizer on
/// the active face, dual feasible). Returns the active-set changes made
/// (each guess added counts as one).
///
/// Adding the guesses one Householder update at a time cost `O(n^2)` each
/// at BLAS-2 speed, and at 16 aircraft (`n` = 976, about 600 guesses) it
/// was most of each QP. Tried and dropped: dropping every negative
/// multiplier at once and factoring the rest again (up to three rounds):
/// on 16 aircraft, N_c = 25, the main loop then added back 1000-1800
/// constraints per early QP and the solve went from 50 to 59 s.
pub(super) fn warm_start(
    w: &mut Work<'_>,
    warm: &[Con],
    b_of: &dyn Fn(Con) -> f64,
    norms: &[f64],
    g: &[f64],
    x: &mut [f64],
) -> u32 {
    let n = w.n;
    let m = norms.len();
    let mut seen_row = vec![false; m];
    let mut seen_var = vec![false; n];
    let guess: Vec<Con> = warm
        .iter()
        .copied()
        .filter(|&c| {
            let fresh = match c {
                Con::Row(i, _) => {
                    i < m && norms[i] > 0.0 && !std::mem::replace(&mut seen_row[i], true)
                }
                Con::Var(j, _) => j < n && !std::mem::replace(&mut seen_var[j], true),
            };
            fresh && !w.is_active(c) && b_of(c).is_finite()
        })
        .collect();
    let mut changes = add_block(w, &guess) as u32;
    // the multipliers on each face from J'g, which the drops rotate along
    // with J (O(q^2) per drop); the minimizer itself once at the end
    let mut c = jt_vec(w, g);
    face_multipliers(w, b_of, &c);
    loop {
        let worst = (0..w.q())
            .filter(|&k| !w.eq[k] && w.u[k] < 0.0)
            .min_by(|&a, &b| w.u[a].total_cmp(&w.u[b]));
        let Some(k) = worst else {
            face_minimizer(w, b_of, g, x);
            return changes;
        };
        w.drop(k, &mut c);
        changes += 1;
        face_multipliers(w, b_of, &c);
    }
}

/// Add the constraints `cons` (inactive, distinct) to the active set at
/// once, by blocks (BLAS-3) instead of one Householder update each: with
/// `D = J' N` for their normals `N`, its trailing rows `D_2 = Q_2 [R_22; 0]`
/// (faer's blocked QR), `R <- [[R_11, D_1], [0, R_22]]` and `J_2 <- J_2
/// Q_2`. A constraint nearly dependent on those before it (`|R_jj| <= 1e-6
/// max |D_j|`, the test of the one-at-a-time warm start) is left out and
/// the rest factored again (removing a dependent column leaves the others'
/// `R_jj` as they were); the main loop adds it if the QP needs it. The
/// multipliers of the new constraints are left at 0: the caller computes
/// the face minimizer. Returns the number added.
fn add_block(w: &mut Work<'_>, cons: &[Con]) -> usize {
    use faer::linalg::householder::{
        apply_block_householder_sequence_on_the_right_in_place_scratch,
        apply_block_householder_sequence_on_the_right_in_place_with_conj,
    };
    use faer::linalg::qr::no_pivoting::factor as qr;
    use faer::Conj;
    let n = w.n;
    let q = w.q();
    let cons = &cons[..cons.len().min(n - q)];
    if cons.is_empty() {
        return 0;
    }
    let nc = cons.len();
    let (dt, scale) = normals_image(w, cons);
    let mut keep: Vec<usize> = (0..nc).collect();
    let p = n - q;
    loop {
        // (k <= p: `cons` was cut to the free dimensions)
        let k = keep.len();
        if k == 0 {
            return 0;
        }
        let mut d2 = Mat::<f64>::zeros(p, k);
        for (c, &ci) in keep.iter().enumerate() {
            for r in 0..p {
                d2[(r, c)] = dt[(q + r) * nc + ci];
            }
        }
        let bs = qr::recommended_block_size::<f64>(p, k);
        let mut hf = Mat::<f64>::zeros(bs, k);
        let req = qr::qr_in_place_scratch::<f64>(p, k, bs, Par::Seq, Default::default())
            .or(apply_block_householder_sequence_on_the_right_in_place_scratch::<f64>(p, bs, n));
        let mut buf = faer::dyn_stack::MemBuffer::new(req);
        let stack = faer::dyn_stack::MemStack::new(&mut buf);
        qr::qr_in_place(
            d2.as_mut(),
            hf.as_mut(),
            Par::Seq,
            stack,
            Default::default(),
        );
        // dependent columns: drop them and factor the rest again
        let before = keep.len();
        let mut c = 0;
        keep.retain(|&ci| {
            let rjj = d2[(c, c)].abs();
            c += 1;
            !(scale[ci] == 0.0 || rjj <= 1e-6 * scale[ci])
        });
        if keep.len() < before {
            continue;
        }
        // J_2 <- J_2 Q_2
        let stack = faer::dyn_stack::MemStack::new(&mut buf);
        apply_block_householder_sequence_on_the_right_in_place_with_conj(
            d2.as_ref(),
            hf.as_ref(),
            Conj::No,
            MatMut::from_column_major_slice_mut(&mut w.j[q * n..], n, p),
            Par::Seq,
            stack,
        );
        // R's new columns: D_1 above, R_22 below
        for (c, &ci) in keep.iter().enumerate() {
            let dst = (q + c) * n;
            for r in 0..q {
                w.r[dst + r] = dt[r * nc + ci];
            }
            for r in 0..=c {
                w.r[dst + q + r] = d2[(r, c)];
            }
        }
        for &ci in &keep {
            let c = cons[ci];
            w.act.push(c);
            w.u.push(0.0);
            w.eq.push(false);
            w.mark(c, true);
        }
        return k;
    }
}

/// `D = J' N` for the normals `N` of `cons` (row-major `n x nc`: each
/// column of `J` writes one contiguous row) and the largest magnitude per
/// column.
fn normals_image(w: &Work<'_>, cons: &[Con]) -> (Vec<f64>, Vec<f64>) {
    let n = w.n;
    let nc = cons.len();
    // D = J' N, streaming J once (column k of J against every normal:
    // one gather per normal entry from a column in cache, where J' n_c
    // one constraint at a time gathers from all of J for each); the
    // normals' entries (sign included) gathered first
    let mut ptr = Vec::with_capacity(cons.len() + 1);
    let (mut cols, mut vals) = (Vec::new(), Vec::new());
    ptr.push(0);
    for &c in cons {
        match c {
            Con::Row(i, s) => {
                for p in w.rows.ptr[i]..w.rows.ptr[i + 1] {
                    cols.push(w.rows.col[p]);
                    vals.push(s * w.rows.val[w.rows.src[p]]);
                }
            }
            Con::Var(jv, s) => {
                cols.push(jv);
                vals.push(s);
            }
        }
        ptr.push(cols.len());
    }
    // D row-major (each column of J writes one contiguous row of D); the
    // constraints still in play are the columns `keep`
    let mut dt = vec![0.0; n * nc];
    for (jk, row) in w.j.chunks_exact(n).zip(dt.chunks_exact_mut(nc)) {
        for (ci, o) in row.iter_mut().enumerate() {
            let (a, b) = (ptr[ci], ptr[ci + 1]);
            *o = cols[a..b]
                .iter()
                .zip(&vals[a..b])
                .map(|(&c, &v)| v * jk[c])
                .sum();
        }
    }
    let mut scale = vec![0.0f64; nc];
    for row in dt.chunks_exact(nc) {
        for (s, &v) in scale.iter_mut().zip(row) {
            *s = s.max(v.abs());
        }
    }
    (dt, scale)
}
