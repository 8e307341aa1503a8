#!/usr/bin/env bash
# `tierflow render`, `tierflow mumford-shah` and `tierflow bench` under mpirun against one process, one case per
# ctest entry:
#   run_mpi_cli_tests.sh TIERFLOW_BINARY MPIEXEC SOURCE_DIR WORK_DIR CASE
# CASE: pbvr_2 pbvr_3 raycast_2 raycast_3 global_2 global_3 pvtu_3 mumford_shah_3
# mumford_shah_device_2 bench_2 missing_piece. Images must be the one process's bit for bit (PBVR
# with the same seed, ray casting, global illumination's PNG, Mumford-Shah's cpu and device
# solves); bench_2 checks the multidevice report (tools/cli/command_bench_mpi.h); a missing piece must end every rank with one error line naming it and a non-zero exit (ctest's
# timeout catches a hang). Exit 77: skipped (no VTK Python module to write the .pvtu with).
set -euo pipefail

if [[ $# -ne 5 ]]; then
  echo "usage: $0 TIERFLOW_BINARY MPIEXEC SOURCE_DIR WORK_DIR CASE" >&2
  exit 2
fi
tierflow="$1"
mpiexec="$2"
source_dir="$3"
work="$4/$5"
case_name="$5"
scenes="$source_dir/data/scenes"
small=(--set image.width=64 --set image.height=64)
graded=(--set mesh.cells=8 --set pbvr.p_max=200000 --set pbvr.repetitions=2)

rm -rf "$work"
mkdir -p "$work"

fail() {
  echo "FAIL [$case_name]: $*" >&2
  for log in "$work"/stdout "$work"/stderr; do
    if [[ -s $log ]]; then
      echo "--- ${log##*/}:" >&2
      cat "$log" >&2
    fi
  done
  exit 1
}

# ranks N ARGS...: tierflow ARGS under mpirun with N ranks (oversubscribed past the cores);
# sets $status.
ranks() {
  local count="$1"
  shift
  status=0
  "$mpiexec" -np "$count" --oversubscribe "$tierflow" "$@" >"$work/stdout" 2>"$work/stderr" || status=$?
}

one() {
  "$tierflow" "$@" >"$work/stdout" 2>"$work/stderr" || fail "one process: tierflow $*"
}

# same_image RANKS SCENE ARGS...: the image (and --stats) over RANKS equals one process's.
same_image() {
  local count="$1" scene="$2"
  shift 2
  one render "$scene" -o "$work/one.png" "${small[@]}" "$@"
  ranks "$count" render "$scene" -o "$work/ranks.png" --stats "$work/stats.json" "${small[@]}" "$@"
  [[ $status -eq 0 ]] || fail "mpirun -np $count exited $status"
  grep -q "over $count ranks" "$work/stdout" || fail "rank 0 did not report $count ranks"
  cmp -s "$work/one.png" "$work/ranks.png" || fail "the image over $count ranks differs from one process's"
  [[ $(grep -c '"mpi_seconds"' "$work/stats.json") -eq $count ]] || fail "--stats lacks a share per rank"
}

make_pieces() {
  /usr/bin/python3 -c "import vtk" 2>/dev/null || { echo "skipped: no VTK Python module (python3-vtk9)"; exit 77; }
  "$source_dir/data/make-pvtu.py" "$source_dir/data/meshes/ablation-coarse.vtk" 4 "$work/ablation.pvtu" >/dev/null ||
    fail "data/make-pvtu.py failed"
}
pieces=(--set mesh.file="$work/ablation.pvtu" --set pbvr.p_max=300000)

check_pbvr_2() { same_image 2 "$scenes/pbvr-graded.json" "${graded[@]}"; }
check_pbvr_3() { same_image 3 "$scenes/pbvr-graded.json" "${graded[@]}"; }
check_raycast_2() { same_image 2 "$scenes/marschner-lobb.json"; }
check_raycast_3() { same_image 3 "$scenes/marschner-lobb.json"; }
# Global illumination, each rank sweeping its fragments: the same PNG bytes (test_mpi checks the
# float image within 1e-6), a grazing light and the scene's oblique one (two sweeps).
global=(--set illumination=global --set scattering=0.2
        --set 'lights=[{"direction": [-0.5, 0.6, -0.6]}, {"direction": [3.0, 2.5, -0.1], "intensity": 0.5}]')
check_global_2() { same_image 2 "$scenes/marschner-lobb.json" "${global[@]}"; }
check_global_3() { same_image 3 "$scenes/marschner-lobb.json" "${global[@]}"; }
check_pvtu_3() {
  make_pieces
  same_image 3 "$scenes/pbvr-ablation-coarse.json" "${pieces[@]}"
}
# Mumford-Shah in bands with halo exchange: the same result and edges as one process's cpu solve
# (the committed 96 x 96 shapes image, 4 labels, 30 iterations).
check_mumford_shah_3() {
  local image="$source_dir/data/images/shapes-noisy.png" settings=(--labels 4 --iterations 30 --tolerance 0)
  one mumford-shah "$image" -o "$work/one.png" --edges "$work/one-edges.png" "${settings[@]}"
  ranks 3 mumford-shah "$image" -o "$work/ranks.png" --edges "$work/ranks-edges.png" "${settings[@]}"
  [[ $status -eq 0 ]] || fail "mpirun -np 3 exited $status"
  grep -q "on host, 3 ranks" "$work/stdout" || fail "rank 0 did not report 3 ranks"
  cmp -s "$work/one.png" "$work/ranks.png" || fail "u over 3 ranks differs from one process's"
  cmp -s "$work/one-edges.png" "$work/ranks-edges.png" || fail "the edges over 3 ranks differ from one process's"
}
# tierflow bench --suite multidevice over 2 ranks at a tiny size: rank 0 alone writes the report,
# which has every rank's share, time and MPI time; any other suite is refused by one error line.
check_bench_2() {
  ranks 2 bench --suite multidevice --quick --scene "$scenes/marschner-lobb.json" --out "$work/bench"
  [[ $status -eq 0 ]] || fail "mpirun -np 2 tierflow bench exited $status"
  [[ $(grep -c "^tierflow bench --quick over 2 ranks" "$work/stdout") -eq 1 ]] || fail "rank 0 did not report once"
  /usr/bin/python3 - "$work/bench/multidevice.json" <<'PY' || fail "multidevice.json lacks the ranks' shares"
import json, sys
report = json.load(open(sys.argv[1]))
tables = {table["id"]: table for table in report["tables"]}
rows = tables["ranks"]["rows"]
assert [row["rank"] for row in rows] == [0, 1], rows
assert abs(sum(row["share"] for row in rows) - 1.0) < 1e-9, rows
for row in rows:
    assert row["devices"] >= 1 and row["seconds"] >= 0 and row["mpi_seconds"] > 0, row
frames = tables["frames"]["rows"]
assert len(frames) == 1 and frames[0]["value"] == 2 and frames[0]["frame_ms"] > 0, frames
PY
  [[ -s $work/bench/bench.json && -s $work/bench/multidevice.ranks.csv ]] || fail "bench.json or the CSV is missing"
  ranks 2 bench --suite raycast --quick --out "$work/refused"
  [[ $status -ne 0 ]] || fail "--suite raycast under mpirun exited 0"
  [[ $(grep -c "^tierflow: error:" "$work/stderr") -eq 1 ]] || fail "expected one error line for --suite raycast"
  grep -q "only multidevice runs under mpirun" "$work/stderr" || fail "the refusal does not name the suite"
  [[ ! -e $work/refused/bench.json ]] || fail "a refused run wrote its report"
}
# The device method in bands with halos over 2 ranks: the same PNGs as one process's device solve.
check_mumford_shah_device_2() {
  local image="$source_dir/data/images/shapes-noisy.png" settings=(--labels 4 --iterations 30 --tolerance 0 --method device)
  one mumford-shah "$image" -o "$work/one.png" --edges "$work/one-edges.png" "${settings[@]}"
  ranks 2 mumford-shah "$image" -o "$work/ranks.png" --edges "$work/ranks-edges.png" "${settings[@]}"
  [[ $status -eq 0 ]] || fail "mpirun -np 2 exited $status"
  grep -q "2 ranks" "$work/stdout" || fail "rank 0 did not report 2 ranks"
  cmp -s "$work/one.png" "$work/ranks.png" || fail "u over 2 ranks differs from one process's device solve"
  cmp -s "$work/one-edges.png" "$work/ranks-edges.png" || fail "the edges over 2 ranks differ from one process's"
}
check_missing_piece() {
  make_pieces
  rm "$work/ablation_3.vtu"
  ranks 2 render "$scenes/pbvr-ablation-coarse.json" -o "$work/ranks.png" "${small[@]}" "${pieces[@]}"
  [[ $status -ne 0 ]] || fail "a missing piece exited 0"
  [[ ! -e $work/ranks.png ]] || fail "a failed run wrote its image"
  local errors
  errors=$(grep -c "^tierflow: error:" "$work/stderr" || true)
  [[ $errors -eq 1 ]] || fail "expected one error line, got $errors"
  grep -q "^tierflow: error: reading the mesh pieces failed on rank 1: .*ablation_3.vtu: no such file$" "$work/stderr" ||
    fail "the error does not name the rank and the piece"
}

"check_$case_name"
