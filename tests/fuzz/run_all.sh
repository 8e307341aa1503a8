#!/usr/bin/env bash
# Runs every libFuzzer target for SECONDS from a copy of its seed corpus and writes, per target,
# OUT_DIR/<target>/{log,stats,corpus/,crashes/}, then a table of libFuzzer's final numbers
# (runs, cov, ft, exec/s) on stdout and in OUT_DIR/summary.txt. Exits 1 if any target crashed,
# leaked, timed out or ran out of memory (its reproducer is under OUT_DIR/<target>/crashes/).
#
#   tests/fuzz/run_all.sh BUILD_DIR SECONDS OUT_DIR
#
# BUILD_DIR holds the fuzz_* binaries (a TIERFLOW_FUZZ build's tools/ folder, the build folder
# itself, or a bundle's folder). The corpora are taken from beside this script (corpus/<target>/)
# or from $FUZZ_CORPUS. All targets run at once unless FUZZ_JOBS limits them (2 cores: 2).
# Needs only bash, coreutils, grep and the binaries, so it can travel with them.
set -uo pipefail

[[ $# -eq 3 ]] || { sed -n '2,12p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//' >&2; exit 2; }
seconds="$2"
build="$(cd "$1" && pwd)" || exit 2
mkdir -p "$3" && out="$(cd "$3" && pwd)" || exit 2
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
corpora="${FUZZ_CORPUS:-$here/corpus}"
jobs="${FUZZ_JOBS:-0}"
[[ $seconds =~ ^[0-9]+$ && $seconds -gt 0 ]] || { echo "run_all: SECONDS must be a positive integer" >&2; exit 2; }

binaries=()
for dir in "$build/tools" "$build"; do
  for binary in "$dir"/fuzz_*; do
    [[ -x $binary && -f $binary && $(basename "$binary") != fuzz_make_seeds ]] && binaries+=("$binary")
  done
  [[ ${#binaries[@]} -gt 0 ]] && break
done
[[ ${#binaries[@]} -gt 0 ]] || { echo "run_all: no fuzz_* binaries in $build or $build/tools" >&2; exit 2; }

# Bounds for every target: inputs up to 64 KiB (the seeds are a few KB; larger inputs only slow
# the parsers down), 2 GiB of memory (a parser that allocates what a header claims before checking
# it against the file is a finding), 10 s per input (a hang is a finding too).
options=(-max_len=65536 -rss_limit_mb=2048 -timeout=10 -print_final_stats=1)
# OpenCL loaders keep allocations until exit by design; the parsers are checked by ASan itself.
# allocator_may_return_null: an allocation past ASan's limit (a size read from the data) fails as
# it would in a release build, so the parser's handling of it is what runs (-rss_limit_mb still
# catches allocations that succeed and are too large).
export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=0:allocator_may_return_null=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
# Stack traces with names: the sanitizers find llvm-symbolizer only by an explicit path here.
if [[ -z ${ASAN_SYMBOLIZER_PATH:-} ]] && symbolizer="$(command -v llvm-symbolizer)"; then
  export ASAN_SYMBOLIZER_PATH="$symbolizer" UBSAN_SYMBOLIZER_PATH="$symbolizer"
fi

run_one() {
  local binary="$1" target dir
  target="$(basename "$binary")"
  dir="$out/$target"
  rm -rf "$dir"
  mkdir -p "$dir/corpus" "$dir/crashes"
  if [[ -d $corpora/$target ]]; then cp -R "$corpora/$target/." "$dir/corpus/"; fi
  # Each target in its own folder, so that scratch files and libFuzzer's own files never mix.
  # FUZZ_RUNS (CI): a fixed number of inputs from a fixed seed instead of a time, so that a run
  # sees the same inputs every time and CI cannot fail by chance on a finding of the day.
  local budget=(-max_total_time="$seconds")
  [[ -n ${FUZZ_RUNS:-} ]] && budget=(-runs="$FUZZ_RUNS" -seed=1)
  (cd "$dir" && exec "$binary" "${options[@]}" "${budget[@]}" \
     -artifact_prefix="$dir/crashes/" corpus) >"$dir/log" 2>&1
  echo $? >"$dir/status"
}

running=0
for binary in "${binaries[@]}"; do
  if [[ $jobs -gt 0 && $running -ge $jobs ]]; then
    wait -n
    running=$((running - 1))
  fi
  run_one "$binary" &
  running=$((running + 1))
done
wait

# libFuzzer's last status line ("#123 DONE cov: 456 ft: 789 corp: ...") and its final stats.
field() { grep -o "$2: *[0-9]*" <<<"$1" | tail -n 1 | grep -o '[0-9]*$'; }
failed=0
{
  printf '%-24s %10s %8s %8s %8s %8s %7s %s\n' target runs cov ft exec/s corpus rss_mb result
  for binary in "${binaries[@]}"; do
    target="$(basename "$binary")"
    dir="$out/$target"
    log="$(cat "$dir/log" 2>/dev/null)"
    last="$(grep -E '^#[0-9]+' <<<"$log" | tail -n 1)"
    runs="$(field "$log" 'stat::number_of_executed_units')"
    rate="$(field "$log" 'stat::average_exec_per_sec')"
    rss="$(field "$log" 'stat::peak_rss_mb')"
    crashes=("$dir"/crashes/*)
    [[ -e ${crashes[0]} ]] || crashes=()
    status="$(cat "$dir/status" 2>/dev/null || echo '?')"
    result=ok
    if [[ $status != 0 || ${#crashes[@]} -gt 0 ]]; then
      result="FAILED (exit $status, ${#crashes[@]} reproducer(s) in $dir/crashes)"
      failed=1
    fi
    printf '%-24s %10s %8s %8s %8s %8s %7s %s\n' "$target" "${runs:-?}" "$(field "$last" cov)" \
      "$(field "$last" ft)" "${rate:-?}" "$(ls "$dir/corpus" | wc -l)" "${rss:-?}" "$result"
    printf 'runs=%s cov=%s ft=%s exec_per_s=%s peak_rss_mb=%s status=%s\n' "${runs:-?}" "$(field "$last" cov)" \
      "$(field "$last" ft)" "${rate:-?}" "${rss:-?}" "$status" >"$dir/stats"
  done
} >"$out/summary.txt"
cat "$out/summary.txt"
if [[ $failed -ne 0 ]]; then
  echo "run_all: a target failed; its log is $out/<target>/log" >&2
  grep -l -E 'ERROR: (AddressSanitizer|libFuzzer|LeakSanitizer)|runtime error:|deadly signal' "$out"/*/log >&2
fi
exit "$failed"
