#!/usr/bin/env bash
# The main job: set up (idempotent), then run the full node graph on the default scenario
# (j-turn: mu 0.8, 25 -> 44 km/h, rear-right motor gain x0.3 at 2.3 s) with the fault-tolerant
# controller, in lockstep, recording the run; writes out/main/summary.json, plots and the bag.
#   bash scripts/run.sh [bringup options, e.g. --scenario lane-change --clock realtime]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh"
# shellcheck source=env.sh
source "$root/scripts/env.sh"
out="$root/out/main"
mkdir -p "$out"
bag="$out/bag_$(date +%Y_%m_%d-%H_%M_%S)"
python "$root/scripts/bringup.py" --summary "$out/summary.json" --plot "$out/plots" \
    --record "$bag" "$@"
if [ -d "$bag" ] && [ -f "$root/scripts/report.py" ]; then
    python "$root/scripts/report.py" "$bag" --out "$out/report" >/dev/null
fi
echo "[run] summary: $out/summary.json; plots: $out/plots; bag: $bag" >&2
