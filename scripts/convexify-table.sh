#!/bin/bash
# The CONVEXIFY_MAX_VIOL table of docs/solvers.md ("Convexification near
# feasibility"): the CI suite's 12 cases (suites/ci.json) by the SQP alone,
# the default pipeline, once per value of option `convexify_max_viol`
# (and once with `convexify = false`); prints one Markdown row per value:
# the SQP iterations over the 12 cases, the cases with fewer / more
# iterations than the default, the largest relative change of J against
# the default, and the cases solved (converged, fine-grid check holds).
#   scripts/convexify-table.sh [WORKDIR]     (default /tmp/ctp-convexify)
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-/tmp/ctp-convexify}
CTP=${CTP:-target/release/ctp}
mkdir -p "$W"
spec() { # name options-json
  python3 - "$W/$1.json" "$2" <<'PY'
import json, sys
ci = json.load(open("suites/ci.json"))
ci["backends"] = ["sqp"]
ci["settings"]["options"] = {"sqp": json.loads(sys.argv[2])}
for g in ci["generated"]:
    g["name"] = "gen"
json.dump(ci, open(sys.argv[1], "w"), indent=1)
PY
}
run() { # name options-json
  spec "$1" "$2"
  rm -rf "$W/$1"
  # (one job: the iterations do not depend on it, and the times stay comparable)
  $CTP suite "$W/$1.json" --out "$W/$1" --jobs 1 >/dev/null
}
run none '{"convexify": "false"}'
for v in 1e-3 1e-2 1e-1 1e300; do run "v$v" "{\"convexify_max_viol\": \"$v\"}"; done
python3 - "$W" <<'PY'
import json, os, sys
w = sys.argv[1]
def load(name):
    recs = {}
    for line in open(os.path.join(w, name, "results.jsonl")):
        r = json.loads(line)
        recs[r["case"]] = r
    return recs
base = load("v1e-2")
print("| `convexify_max_viol` | SQP iterations (12 cases) | fewer / more | J | solved (converged, check holds) |")
print("|---|---|---|---|---|")
for name, label in [("none", "none (`convexify = false`)"), ("v1e-3", "1e-3"),
                    ("v1e-2", "1e-2 (default)"), ("v1e-1", "1e-1"), ("v1e300", "every iterate")]:
    r = load(name)
    it = sum(x["iterations"] for x in r.values())
    fewer = sum(r[k]["iterations"] < base[k]["iterations"] for k in r)
    more = sum(r[k]["iterations"] > base[k]["iterations"] for k in r)
    dj = max(abs(r[k]["objective"] - base[k]["objective"]) / abs(base[k]["objective"])
             for k in r if r[k]["objective"] and base[k]["objective"])
    solved = sum(x["solved"] for x in r.values())
    if name == "v1e-2":
        print("| %s | %d | - | - | %d |" % (label, it, solved))
    else:
        print("| %s | %d | %d / %d | %.1e | %d |" % (label, it, fewer, more, dj, solved))
PY
