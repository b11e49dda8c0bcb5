#!/usr/bin/env python3
"""The heuristic audit table of docs/solvers.md ("Heuristics"): every
heuristic of the SQP switched off in turn, on the same cases, the default
pipeline (`ctp solve`), one process at a time.

    scripts/heuristic-audit.py [--ctp target/release/ctp] [--work DIR]
        [--cases a,b,...] [--configs name,...]

(from the repository root, after `cargo build --release --features ipopt`)

Cases are generated into DIR (lanes, crossing) or copied (scenarios). Prints
one Markdown table: per configuration and case the status, J, SQP
iterations (all stages) and the solve time (sum of the stages)."""
import argparse, json, os, subprocess, sys, time

CASES = {
    "gen2": ["--vehicles", "2", "--seed", "1"],
    "gen3": ["--vehicles", "3", "--seed", "1"],
    "gen3s2": ["--vehicles", "3", "--seed", "2"],
    "scenario1": "scenarios/scenario1.json",
    "scenario2": "scenarios/scenario2.json",
    "cross4s1": ["--vehicles", "4", "--layout", "crossing", "--seed", "1"],
    "cross4s2": ["--vehicles", "4", "--layout", "crossing", "--seed", "2"],
    "cross4s3": ["--vehicles", "4", "--layout", "crossing", "--seed", "3"],
    "cross6s1": ["--vehicles", "6", "--layout", "crossing", "--seed", "1"],
    "cross6s2": ["--vehicles", "6", "--layout", "crossing", "--seed", "2"],
    "lanes8": ["--vehicles", "8", "--seed", "1"],
    "cross8": ["--vehicles", "8", "--layout", "crossing", "--seed", "1"],
    "cross8s2": ["--vehicles", "8", "--layout", "crossing", "--seed", "2"],
    "cross8s3": ["--vehicles", "8", "--layout", "crossing", "--seed", "3"],
    "cross8s4": ["--vehicles", "8", "--layout", "crossing", "--seed", "4"],
    "lanes16": ["--vehicles", "16", "--seed", "1"],
    "cross16": ["--vehicles", "16", "--layout", "crossing", "--seed", "1"],
    "lanes24": ["--vehicles", "24", "--seed", "1"],
    "lanes32": ["--vehicles", "32", "--seed", "1"],
    "cross32": ["--vehicles", "32", "--layout", "crossing", "--seed", "1"],
    "lanes66": ["--vehicles", "66", "--seed", "1"],
}
# heuristic -> the options that switch it off
CONFIGS = {
    "default": [],
    "eigen off (shift)": ["hessian_modification=shift"],
    "reduced Hessian model": ["hessian_modification=reduced"],
    "convexify off": ["convexify=false"],
    "feasibility steps off": ["feasibility_steps=false"],
    "elastic step unbounded": ["elastic_step_bound=1e9"],
    "within-reach trim off": ["elastic_reach_trim=false"],
    "initial radius 1e9": ["initial_screening_radius=1e9"],
    "warm active sets off": ["warm_active_set=false"],
    "cold IPM QP off": ["cold_qp=dual"],
    "cold QP by clarabel from 600": ["cold_qp=clarabel", "cold_qp_min_vars=600"],
    "cold QP by ipm from 600": ["cold_qp=ipm", "cold_qp_min_vars=600"],
    "cold QP by clarabel from 1000": ["cold_qp=clarabel", "cold_qp_min_vars=1000"],
    "cold QP by ipm from 1000": ["cold_qp=ipm", "cold_qp_min_vars=1000"],
    "sparse linear algebra": ["linear_algebra=sparse"],
    "SOC off": ["second_order_correction=false"],
    "step box off": ["step_box=false"],
    "blocks off": ["qp_blocks=false"],
}


def case_file(ctp, work, name):
    path = os.path.join(work, name + ".json")
    spec = CASES[name]
    if not os.path.exists(path):
        if isinstance(spec, str):
            with open(spec) as f, open(path, "w") as g:
                g.write(f.read())
        else:
            subprocess.run([ctp, "generate", *spec, "--out", path], check=True,
                           stdout=subprocess.DEVNULL)
    return path


def run(ctp, work, case, opts, limit):
    out = os.path.join(work, "sol.json")
    if os.path.exists(out):
        os.remove(out)
    cmd = [ctp, "solve", case_file(ctp, work, case), "--quiet", "--time-limit", str(limit), "--out", out]
    for o in opts:
        cmd += ["--option", o]
    t = time.time()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.time() - t
    if not os.path.exists(out):
        err = (p.stderr.strip().splitlines() or ["?"])[-1]
        return {"status": "error: " + err[:60], "wall": wall}
    d = json.load(open(out))
    st = d["stages"]
    counters = {}
    for s in st:
        for k, v in (s.get("counters") or {}).items():
            if k.startswith("cold_") or k.startswith("elastic"):
                counters[k] = counters.get(k, 0) + v
    # every run's raw figures on stderr (J to the last bit, per stage)
    print(json.dumps({"case": case, "opts": opts, "verdict": d["verdict"], "J": repr(d["objective"]),
                      "stages": [[s["iterations"], round(s["solve_time_s"], 2)] for s in st],
                      "counters": counters, "wall": round(wall, 1)}), file=sys.stderr, flush=True)
    return {
        "status": d["verdict"],
        "J": d["objective"],
        "it": sum(s["iterations"] for s in st),
        "time": sum(s["solve_time_s"] for s in st),
        "wall": wall,
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ctp", default="target/release/ctp")
    ap.add_argument("--work", default="/tmp/ctp-heuristic-audit")
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--configs", default=",".join(CONFIGS))
    ap.add_argument("--time-limit", default=300)
    a = ap.parse_args()
    os.makedirs(a.work, exist_ok=True)
    cases = a.cases.split(",")
    configs = a.configs.split(",")
    print("| heuristic off | " + " | ".join(cases) + " |")
    print("|---|" + "---|" * len(cases))
    base = {}
    for cfg in configs:
        cells = []
        for case in cases:
            r = run(a.ctp, a.work, case, CONFIGS[cfg], a.time_limit)
            if "J" not in r:
                cells.append(r["status"])
                continue
            if cfg == "default":
                base[case] = r
            b = base.get(case)
            ok = "" if r["status"].startswith("converged, fine-grid check holds") else " " + r["status"]
            dj = ""
            if b and cfg != "default":
                dj = " (%+.2g %%)" % (100 * (r["J"] - b["J"]) / b["J"])
            cells.append("J %.6f%s, %d it, %.1f s%s" % (r["J"], dj, r["it"], r["time"], ok))
        print("| %s | %s |" % (cfg, " | ".join(cells)), flush=True)


if __name__ == "__main__":
    sys.exit(main())
