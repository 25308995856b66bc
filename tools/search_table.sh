#!/bin/bash
# Every row of the README's decision-time search tables: tapnet-bench on the same 200 seeded instances,
# one run at a time, each row's JSON and log under OUT (a row already there is not run again).
#   tools/search_table.sh OUT
set -euo pipefail
out=${1:?usage: tools/search_table.sh OUT}
cd "$(dirname "$0")/.."
mkdir -p "$out"
row() {  # name generator boxes target policy
  [ -f "$out/$1.json" ] && return
  .venv/bin/tapnet-bench --generate "$2" --count 200 --boxes "$3" --seed 0 --target "$4" --policy "$5" \
    --out "$out/$1.json" > "$out/$1.log" 2>&1
  echo "$1: $(grep -E '^(C|delta_N_t|ms_per_decision) ' "$out/$1.log" | tr -s ' ' | tr '\n' ' ')"
}
single=models/tapnet-pp-rand-single.pt multi=models/tapnet-pp-rand-multi-last.pt ppsg=models/tapnet-pp-ppsg-single.pt
for kd in 4/1 8/1 16/1 32/1 8/2 16/2 4/3 4; do row "single-${kd/\//-}" rand 20 single "tapnet++-search:$single@$kd"; done
for kd in 4/1 8/1 16/1 4/3 32/1 16/2 32/2 3; do row "ml-${kd/\//-}" rand 20 multi-last "tapnet++-search:$multi@$kd"; done
row fix-single-16-1 fix 20 single "tapnet++-search:$single@16/1"
row fix-single-16-2 fix 20 single "tapnet++-search:$single@16/2"
row ppsg-single-16-1 ppsg 10 single "tapnet++-search:$ppsg@16/1"
row ppsg-ml-16-1 ppsg 10 multi-last "tapnet++-search:$ppsg@16/1"
