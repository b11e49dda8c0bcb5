//! What `ctp bench` measures in its own process: medians of timed
//! repetitions, section (a)'s evaluations, and the machine it runs on
//! (load, peak memory, processor, commit, date).

use super::report::{EvalRow, ProfileRow};
use super::{CONTROL_POINTS, NC_FULL};
use crate::pipeline::{problem4, SolveOptions};
use crate::CtpError;
use ctp_autodiff::Nlp;
use ctp_model::scenario::Scenario;
use std::process::Command;
use std::time::Instant;

pub(super) fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let k = v.len();
    if k % 2 == 1 {
        v[k / 2]
    } else {
        0.5 * (v[k / 2 - 1] + v[k / 2])
    }
}

fn timed<F: FnMut()>(reps: usize, mut f: F) -> f64 {
    let mut t: Vec<f64> = (0..reps.max(1))
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    median(&mut t)
}

/// /proc/loadavg, zeros where unavailable.
pub fn load_average() -> [f64; 3] {
    let s = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let mut it = s.split_whitespace().map(|w| w.parse().unwrap_or(0.0));
    [
        it.next().unwrap_or(0.0),
        it.next().unwrap_or(0.0),
        it.next().unwrap_or(0.0),
    ]
}

/// VmHWM (peak resident set) of this process in kB, 0 where unavailable.
pub fn peak_rss_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

/// Section (a) for one scenario.
pub fn eval_row(sc: &Scenario, reps: usize) -> Result<EvalRow, CtpError> {
    let opts = SolveOptions {
        collocation: Some(NC_FULL),
        control_points: Some(CONTROL_POINTS),
        ..SolveOptions::default()
    };
    let p4 = problem4(sc, &opts)?;
    let start = p4.initial_guess();
    let mut build_err = None;
    let build_s = timed(reps, || {
        if let Err(e) = p4.build(&start) {
            build_err = Some(e);
        }
    });
    if let Some(e) = build_err {
        return Err(e.into());
    }
    let nlp = p4.build(&start)?;
    let (n, m) = (nlp.num_vars(), nlp.num_cons());
    let jn = nlp.jacobian_structure().nnz();
    let hn = nlp.hessian_structure().nnz();
    let x = nlp.initial_point().to_vec();
    let lambda: Vec<f64> = (0..m).map(|i| 1.0 + (i % 7) as f64).collect();
    let (mut g, mut c) = (vec![0.0; n], vec![0.0; m]);
    let (mut jv, mut hv) = (vec![0.0; jn], vec![0.0; hn]);
    let mut sink = 0.0;
    let eval_s = [
        timed(reps, || sink += nlp.objective(&x)),
        timed(reps, || nlp.gradient(&x, &mut g)),
        timed(reps, || nlp.constraints(&x, &mut c)),
        timed(reps, || nlp.jacobian_values(&x, &mut jv)),
        timed(reps, || nlp.hessian_values(&x, 1.0, &lambda, &mut hv)),
    ];
    std::hint::black_box((sink, &g, &c, &jv, &hv));
    let mut prof = nlp.profile_hessian(&x);
    for _ in 1..reps {
        for (a, b) in prof.iter_mut().zip(nlp.profile_hessian(&x)) {
            a.1 = a.1.min(b.1);
        }
    }
    prof.sort_by(|a, b| b.1.total_cmp(&a.1));
    Ok(EvalRow {
        scenario: sc.name.clone(),
        sizes: [n, m, jn, hn],
        repetitions: reps,
        build_s,
        eval_s,
        hessian_profile: prof
            .into_iter()
            .map(|(kind, time_s, terms)| ProfileRow {
                kind,
                terms,
                time_s,
            })
            .collect(),
    })
}

/// Output of a command, trimmed (`None` if it cannot run or fails).
fn command_output(program: &str, args: &[&str]) -> Option<String> {
    let out = Command::new(program).args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// `uname -m` and the processor model of /proc/cpuinfo.
pub fn machine() -> String {
    let arch = command_output("uname", &["-m"]).unwrap_or_else(|| std::env::consts::ARCH.into());
    let model = std::fs::read_to_string("/proc/cpuinfo").ok().and_then(|c| {
        c.lines()
            .find(|l| l.starts_with("model name"))
            .and_then(|l| l.split_once(':'))
            .map(|(_, m)| m.trim().to_string())
    });
    match model {
        Some(m) => format!("{arch}, {m}"),
        None => arch,
    }
}

/// The git commit of the current directory's tree (`-dirty` when it has
/// uncommitted changes), or `unknown`.
pub fn git_commit() -> String {
    match command_output("git", &["rev-parse", "--short=12", "HEAD"]) {
        Some(c) => {
            match command_output("git", &["status", "--porcelain", "--untracked-files=no"]) {
                Some(st) if !st.is_empty() => format!("{c}-dirty"),
                _ => c,
            }
        }
        None => "unknown".into(),
    }
}

/// `YYYY-MM-DD HH:MM UTC` of a Unix time (the civil calendar from days,
/// H. Hinnant's `civil_from_days`).
pub fn utc_date(unix_s: u64) -> String {
    let days = (unix_s / 86_400) as i64;
    let (hh, mm) = ((unix_s % 86_400) / 3600, (unix_s % 3600) / 60);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02} {hh:02}:{mm:02} UTC")
}
