#!/usr/bin/env bash
# One call of a time-limited device (the project's device tool), on the GPU machine:
#
#   tools/nvidia/run-pack.sh PACK [STEP...]
#
# unpacks PACK (a `bundle.sh --pack` archive, e.g. .gpu-pack/gpu-mpi.tar.xz) into .gpu/ and runs
# its run-targets, only the STEPs named where given, with the deadline DL seconds (default 470)
# counted from the start of this script; results go to $OUT as run-targets packs them. Then the
# dependent chain and the warm-frame tables, for the call's own output.
set -u
start=$(date +%s)
pack=${1:?usage: run-pack.sh PACK [STEP...]}
shift
rm -rf .gpu && mkdir -p .gpu && tar -xJf "$pack" -C .gpu || { echo "run-pack: cannot unpack $pack" >&2; exit 9; }
echo "run-pack: unpacked $pack in $(( $(date +%s) - start )) s"
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv 2>/dev/null
STEPS="$*" DEADLINE=$(( ${DL:-470} - ($(date +%s) - start) )) .gpu/run-targets
results=.gpu/results
tail -25 "$results/bench_dispatcher.txt" 2>/dev/null
for log in "$results"/suite_*.txt; do [ -f "$log" ] && grep -A12 "^Warm frames" "$log"; done | head -80
