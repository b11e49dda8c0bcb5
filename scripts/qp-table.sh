#!/bin/bash
# The QP-solver table of docs/solvers.md ("The QP solvers"): records the
# QPs the SQP meets on each case (CTP_QP_DUMP, default pipeline) and times
# every candidate QP solver on them (examples/qp_replay.rs).
#   scripts/qp-table.sh [WORKDIR [CASE...]]   (default /tmp/ctp-qp-table,
#   every case; with CASEs only those are recorded and replayed)
# Cases: generated 2 and 3 aircraft (the CI suite's generator), both
# scenarios, lanes of 4, 8, 16 and 32 aircraft, 8 crossing aircraft. Fleets of
# 16 and more keep every 5th / 10th QP (and every cold or elastic one).
# The sparse path: 64 aircraft at m = 21 (4096 variables), its first grid
# for 120 s, every 10th QP, replayed without the dense candidates.
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-/tmp/ctp-qp-table}
shift || true
CASES=${*:-gen2 gen3 scenario1 scenario2 lanes4 lanes8 cross8 lanes16 lanes32 lanes64}
mkdir -p "$W/cases" "$W/rec"
cargo build --release --features ipopt --bin ctp --example qp_replay
CTP=target/release/ctp
gen() { [ -f "$W/cases/$1.json" ] || $CTP generate "${@:2}" --out "$W/cases/$1.json" >/dev/null; }
gen gen2 --vehicles 2 --seed 1
gen gen3 --vehicles 3 --seed 1
gen lanes4 --vehicles 4 --seed 1
gen lanes8 --vehicles 8 --seed 1
gen lanes16 --vehicles 16 --seed 1
gen lanes32 --vehicles 32 --seed 1
gen cross8 --vehicles 8 --layout crossing --seed 1
gen lanes64 --vehicles 64 --seed 1
cp scenarios/scenario1.json "$W/cases/scenario1.json"
cp scenarios/scenario2.json "$W/cases/scenario2.json"
record() { # case every [time limit] [solve options...]
  [[ " $CASES " == *" $1 "* ]] || return 0
  rm -rf "$W/rec/$1"
  CTP_QP_DUMP="$W/rec/$1" CTP_QP_DUMP_EVERY=$2 $CTP solve "$W/cases/$1.json" --quiet \
    --time-limit "${3:-300}" "${@:4}" --out "$W/rec/$1.solution.json" |
    grep -E '^(status|objective J|solve time|iterations)' || true
}
for c in gen2 gen3 scenario1 scenario2; do record $c 1; done
record lanes4 1
record lanes8 2
record cross8 2
record lanes16 5
record lanes32 10
record lanes64 10 120 --control-points 21
dense=()
for c in $CASES; do [ "$c" = lanes64 ] || dense+=("$W/rec/$c"); done
if [ ${#dense[@]} -gt 0 ]; then
  target/release/examples/qp_replay --repeat 3 --csv "$W/qps.csv" "${dense[@]}"
fi
if [[ " $CASES " == *" lanes64 "* ]]; then
  target/release/examples/qp_replay --repeat 1 --skip active_set,blocks --csv "$W/qps-sparse.csv" "$W"/rec/lanes64
fi
