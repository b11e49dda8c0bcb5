//! `ctp suite`: each run of a suite in a fresh child process of this
//! binary (`ctp suite --run-json RUN`), with a wall-clock allowance.
//!
//! The child is the `ctp` binary itself, so it knows exactly the backends of
//! [`crate::registry`]: the built-in ones and the external adapters compiled
//! in by cargo features. A library user whose registry holds backends of
//! their own runs a suite in-process instead
//! (`ctp_pipeline::suite::run_parallel` with
//! `|run| ctp_pipeline::suite::run_one(run, &registry)`), or builds a binary
//! of their own that answers `suite --run-json RUN` by printing
//! `run_one(&run, &their_registry).to_line()` and passes its path to
//! [`run_in_child`].

use crate::suite::{Record, Run};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Solves a closed-loop simulation's child is allowed time for (the plan
/// and its re-plans, each under `time_limit_s`).
pub const SIMULATION_SOLVES: f64 = 25.0;

/// Wall-clock allowance of a child: `1.5 * time_limit_s * repeats + 10` s
/// (a simulation: [`SIMULATION_SOLVES`] solves in place of the repeats).
pub fn allowance(run: &Run) -> Duration {
    let repeats = if run.simulate.is_some() {
        SIMULATION_SOLVES
    } else {
        run.settings.repeats.max(1) as f64
    };
    Duration::from_secs_f64(1.5 * run.settings.time_limit_s * repeats + 10.0)
}

/// The binary the children run: on Linux `/proc/PID/exe` of this process,
/// which stays the binary this process was started from even when
/// `target/release/ctp` is rebuilt mid-suite (the old file lives on while
/// this process runs); no copy is made, so an interrupted suite leaves no
/// temporary file. Elsewhere the current executable's path.
pub fn child_exe() -> PathBuf {
    let own = PathBuf::from(format!("/proc/{}/exe", std::process::id()));
    if own.exists() {
        own
    } else {
        std::env::current_exe().unwrap_or_else(|_| "ctp".into())
    }
}

/// Run one run in a child process of `exe`: single-threaded (the BLAS and
/// OpenMP thread counts are set to 1), killed after [`allowance`]. A child
/// that dies or prints no record gives a `crashed` record, one that is
/// killed a `killed` record.
pub fn run_in_child(exe: &Path, run: &Run) -> Record {
    let json = serde_json::to_string(run).expect("runs serialize");
    let child = Command::new(exe)
        .args(["suite", "--run-json", &json])
        .env("OMP_NUM_THREADS", "1")
        .env("OPENBLAS_NUM_THREADS", "1")
        .env("RAYON_NUM_THREADS", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn();
    let mut child = match child {
        Ok(c) => c,
        Err(e) => {
            return Record::failed(run, "crashed", format!("cannot run {}: {e}", exe.display()))
        }
    };
    let mut out_pipe = child.stdout.take().expect("piped");
    let mut err_pipe = child.stderr.take().expect("piped");
    let out_t = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = out_pipe.read_to_string(&mut s);
        s
    });
    let err_t = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err_pipe.read_to_string(&mut s);
        s
    });
    let t0 = Instant::now();
    let limit = allowance(run);
    let mut killed = false;
    let status = loop {
        match child.try_wait() {
            Ok(Some(s)) => break Some(s),
            Ok(None) if t0.elapsed() > limit => {
                let _ = child.kill();
                killed = true;
                break child.wait().ok();
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(_) => break None,
        }
    };
    let out = out_t.join().unwrap_or_default();
    let err = err_t.join().unwrap_or_default();
    if killed {
        let mut r = Record::failed(
            run,
            "killed",
            format!("still running after {:.0} s: killed", limit.as_secs_f64()),
        );
        r.solve_time_s = t0.elapsed().as_secs_f64();
        return r;
    }
    let line = out.lines().rev().find(|l| l.starts_with('{'));
    match line.map(serde_json::from_str::<Record>) {
        Some(Ok(rec)) => rec,
        _ => {
            let tail: String = err
                .trim()
                .chars()
                .rev()
                .take(300)
                .collect::<Vec<_>>()
                .into_iter()
                .rev()
                .collect();
            Record::failed(
                run,
                "crashed",
                format!(
                    "child exited with {}: {}",
                    status.map_or("no status".into(), |s| s.to_string()),
                    tail.replace('\n', " ")
                ),
            )
        }
    }
}
