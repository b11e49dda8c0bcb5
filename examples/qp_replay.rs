//! Times every candidate QP solver on the QPs the SQP recorded
//! (`CTP_QP_DUMP=DIR`, `ctp_solvers::sqp::record`): `qp_replay [--repeat R]
//! [--csv FILE] [--skip NAME,...] DIR...`, one directory per case (its name
//! labels the rows; `--skip` leaves candidates out, e.g. `active_set,blocks`
//! on the sparse path, where they solve an `n x n` dense copy).
//! Each QP is solved by every candidate in turn, `R` rounds interleaving the
//! candidates (a candidate slower than 1 s runs once); the median time is
//! kept. Prints one Markdown table: per case and class of QP (cold: no
//! active set to start from; elastic: the SQP's step came from the elastic
//! QP), the QPs, their variables, each candidate's total time, how often it
//! was fastest (and by at least 10 %), and the largest difference of its
//! QP value from the dual active-set method's (relative to the larger of
//! its size and 1e-6: in an SQP's tail the QP values are 1e-10, where the
//! interior-point methods' tolerances decide; shown when above 1e-6). `scripts/qp-table.sh` records and
//! replays the cases of docs/solvers.md.
use ctp::solvers::sqp::record::{replay, Candidate, RecordedQp, Replayed};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

const NAMES: [&str; 6] = ["active_set", "blocks", "ipm", "clarabel", "elastic", "sqp"];

#[derive(Default)]
struct Class {
    qps: usize,
    n: usize,
    total: [f64; 6],
    wins: [usize; 6],
    /// Wins by at least 10 % over the second fastest.
    clear_wins: [usize; 6],
    ran: [usize; 6],
    failed: [usize; 6],
    /// Largest relative difference of the QP's value from the reference's
    /// (the dual active-set method's; for the elastic class the SQP's
    /// elastic QP's). Steps may differ along the nearly flat directions an
    /// eigenvalue-modified model leaves.
    worst_gap: [f64; 6],
}

fn candidates(q: &RecordedQp, reference: Option<&Replayed>) -> Vec<(usize, Candidate)> {
    let warm = !q.cold();
    let lam = reference.map_or(0.0, |r| r.lambda_max);
    let mut c = vec![
        (0, Candidate::ActiveSet { warm }),
        (1, Candidate::Blocks { warm }),
        (2, Candidate::Ipm),
        (
            3,
            Candidate::Clarabel {
                nu: q.nu.max(2.0 * lam).max(1.0),
            },
        ),
    ];
    if q.elastic || !q.try_plain {
        c.push((4, Candidate::Elastic));
    }
    c
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// One QP: every candidate's median time and result (the candidates
/// numbered in `skip` left out; the weight of clarabel's candidate from
/// the multipliers of the dual active-set method, or of the interior-point
/// method when that is skipped).
fn time_qp(
    q: &RecordedQp,
    repeat: usize,
    skip: &[usize],
) -> Vec<(usize, f64, Result<Replayed, String>)> {
    let first = match skip.contains(&0) {
        false => replay(q, Candidate::ActiveSet { warm: !q.cold() }).ok(),
        true => replay(q, Candidate::Ipm).ok(),
    };
    let mut cands = candidates(q, first.as_ref());
    cands.retain(|(i, _)| !skip.contains(i));
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); cands.len()];
    let mut results: Vec<Option<Result<Replayed, String>>> = vec![None; cands.len()];
    for round in 0..repeat {
        for (k, &(_, cand)) in cands.iter().enumerate() {
            if round > 0 && times[k][0] > 1.0 {
                continue;
            }
            let t = Instant::now();
            let r = replay(q, cand);
            times[k].push(t.elapsed().as_secs_f64());
            results[k] = Some(r);
        }
    }
    cands
        .iter()
        .enumerate()
        .map(|(k, &(i, _))| (i, median(&mut times[k]), results[k].take().unwrap()))
        .collect()
}

fn class_of(q: &RecordedQp) -> String {
    let kind = if q.elastic || !q.solved {
        "elastic"
    } else if q.cold() {
        "cold"
    } else {
        "warm"
    };
    format!("{kind}{}", if q.sparse { " (sparse)" } else { "" })
}

fn main() -> Result<(), String> {
    let mut args = std::env::args().skip(1);
    let (mut repeat, mut csv, mut dirs, mut skip) = (3usize, None, Vec::new(), Vec::new());
    while let Some(a) = args.next() {
        match a.as_str() {
            "--repeat" => {
                repeat = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .ok_or("--repeat N")?
            }
            "--csv" => csv = Some(args.next().ok_or("--csv FILE")?),
            "--skip" => {
                for name in args.next().ok_or("--skip NAME,...")?.split(',') {
                    let i = NAMES[..5].iter().position(|&n| n == name);
                    skip.push(i.ok_or(format!("--skip: no candidate `{name}`"))?);
                }
            }
            _ => dirs.push(PathBuf::from(a)),
        }
    }
    let mut table: BTreeMap<(String, String), Class> = BTreeMap::new();
    let mut lines = vec![
        "case,file,class,n,rows,route,sqp_s,candidate,seconds,value,lin_viol,iterations,error"
            .to_string(),
    ];
    for dir in &dirs {
        let case = dir
            .file_name()
            .map_or("?".into(), |s| s.to_string_lossy().to_string());
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| format!("{}: {e}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "cbor"))
            .collect();
        files.sort();
        for f in &files {
            let q = RecordedQp::load(f)?;
            let res = time_qp(&q, repeat.max(1), &skip);
            let route: Vec<String> = q.route.iter().map(|(k, v)| format!("{k}:{v}")).collect();
            let class = class_of(&q);
            let e = table.entry((case.clone(), class.clone())).or_default();
            e.qps += 1;
            e.n = q.n;
            // the SQP's own route
            e.total[5] += q.seconds;
            e.ran[5] += 1;
            let ok: Vec<&(usize, f64, Result<Replayed, String>)> =
                res.iter().filter(|r| r.2.is_ok()).collect();
            let plain_ref = if skip.contains(&0) { 2 } else { 0 };
            let reference = res.iter().find(|r| {
                r.0 == if class.starts_with("elastic") {
                    4
                } else {
                    plain_ref
                }
            });
            let vref = reference.and_then(|r| r.2.as_ref().ok()).map(|r| r.value);
            let mut sorted: Vec<(usize, f64)> = ok.iter().map(|r| (r.0, r.1)).collect();
            sorted.sort_by(|a, b| a.1.total_cmp(&b.1));
            if let Some(&(w, tw)) = sorted.first() {
                e.wins[w] += 1;
                if sorted.get(1).is_none_or(|s| s.1 >= 1.1 * tw) {
                    e.clear_wins[w] += 1;
                }
            }
            for (i, t, r) in &res {
                e.ran[*i] += 1;
                e.total[*i] += t;
                let (value, viol, its, err) = match r {
                    Ok(s) => {
                        if let Some(v0) = vref {
                            let gap = (s.value - v0).abs() / v0.abs().max(1e-6);
                            e.worst_gap[*i] = e.worst_gap[*i].max(gap);
                        }
                        (s.value, s.lin_viol, s.iterations, String::new())
                    }
                    Err(m) => {
                        e.failed[*i] += 1;
                        (f64::NAN, f64::NAN, 0, m.replace(',', ";"))
                    }
                };
                lines.push(format!(
                    "{case},{},{class},{},{},{},{:.6},{},{t:.6},{value:.12e},{viol:.3e},{its},{err}",
                    f.file_name().unwrap().to_string_lossy(),
                    q.n,
                    q.rows.len(),
                    route.join(" "),
                    q.seconds,
                    NAMES[*i],
                ));
            }
        }
    }
    if let Some(path) = csv {
        std::fs::write(&path, lines.join("\n") + "\n").map_err(|e| format!("{path}: {e}"))?;
    }
    print_table(&table);
    Ok(())
}

fn print_table(table: &BTreeMap<(String, String), Class>) {
    println!("| case | QPs | class | n | {} |", NAMES.join(" | "));
    println!("|---|---|---|---|{}", "---|".repeat(NAMES.len()));
    for ((case, class), c) in table {
        let cells: Vec<String> = (0..NAMES.len())
            .map(|i| {
                if c.ran[i] == 0 {
                    return "-".into();
                }
                let mut s = format!("{:.3} s", c.total[i]);
                if i < 5 {
                    s += &format!(" ({}/{} wins", c.wins[i], c.clear_wins[i]);
                    if c.failed[i] > 0 {
                        s += &format!(", {} failed", c.failed[i]);
                    }
                    if c.worst_gap[i] > 1e-6 {
                        s += &format!(", value differs {:.0e}", c.worst_gap[i]);
                    }
                    s += ")";
                }
                s
            })
            .collect();
        println!(
            "| {case} | {} | {class} | {} | {} |",
            c.qps,
            c.n,
            cells.join(" | ")
        );
    }
}
