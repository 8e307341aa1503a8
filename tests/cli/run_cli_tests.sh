#!/usr/bin/env bash
# Command-line tests of the `tierflow` tool, one case per ctest entry:
#   run_cli_tests.sh TIERFLOW_BINARY SOURCE_DIR WORK_DIR CASE
# CASE is one of the check_* functions below without the prefix, or "all".
# Only the procedural Marschner-Lobb scene is rendered, so no volume has to be fetched.
set -euo pipefail

if [[ $# -ne 4 ]]; then
  echo "usage: $0 TIERFLOW_BINARY SOURCE_DIR WORK_DIR CASE" >&2
  exit 2
fi
tierflow="$1"
source_dir="$2"
work="$3/$4"
case_name="$4"
scene="$source_dir/data/scenes/marschner-lobb.json"
small=(--set image.width=64 --set image.height=64)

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

# run_tool ARGS...: runs tierflow with stdout/stderr captured; sets $status.
run_tool() {
  status=0
  "$tierflow" "$@" >"$work/stdout" 2>"$work/stderr" || status=$?
}

expect_success() {
  run_tool "$@"
  [[ $status -eq 0 ]] || fail "tierflow $* exited $status, expected 0"
}

# expect_failure ARGS...: non-zero exit, and an error message on stderr.
expect_failure() {
  run_tool "$@"
  [[ $status -ne 0 ]] || fail "tierflow $* exited 0, expected a failure"
  [[ -s $work/stderr ]] || fail "tierflow $* failed without a message"
}

# A tierflow error is exactly one line, "tierflow: error: ...", containing the given text.
expect_one_line_error_naming() {
  local lines
  lines=$(wc -l <"$work/stderr")
  [[ $lines -eq 1 ]] || fail "expected a one-line error, got $lines lines"
  grep -q '^tierflow: error: ' "$work/stderr" || fail "error does not start with 'tierflow: error: '"
  grep -qF -- "$1" "$work/stderr" || fail "error does not name '$1'"
}

has_magic() {  # FILE HEX: the file starts with these bytes
  [[ $(head -c $((${#2} / 2)) "$1" | od -An -tx1 | tr -d ' \n') == "$2" ]]
}

expect_no_leftovers() {  # no temporary files from an atomic write remain in the folder
  local leftovers
  leftovers=$(find "$1" -maxdepth 1 -name '*.tmp-*' | head -n 1)
  [[ -z $leftovers ]] || fail "temporary file left behind: $leftovers"
}

check_render_png_exr() {
  expect_success render "$scene" -o "$work/ml.png" "${small[@]}" --stats "$work/stats.json" --trace "$work/trace.json"
  [[ -s $work/ml.png ]] || fail "no PNG written"
  has_magic "$work/ml.png" 89504e470d0a1a0a || fail "ml.png is not a PNG"
  grep -qF "wrote $work/ml.png (64x64) in " "$work/stdout" || fail "no summary line on stdout"
  grep -q '"render_seconds"' "$work/stats.json" || fail "stats lack render_seconds"
  grep -q '"dispatcher"' "$work/stats.json" || fail "stats lack the dispatcher report"
  grep -q '"width": 64' "$work/stats.json" || fail "stats lack the image width"
  [[ -s $work/trace.json ]] || fail "no trace written"
  # stderr is not a terminal here, so no progress line may appear.
  [[ ! -s $work/stderr ]] || fail "unexpected output on stderr"

  expect_success render "$scene" -o "$work/ml.exr" "${small[@]}"
  [[ -s $work/ml.exr ]] || fail "no EXR written"
  has_magic "$work/ml.exr" 762f3101 || fail "ml.exr is not an OpenEXR file"
  expect_no_leftovers "$work"
}

check_unknown_scene_key() {
  # The shipped scene plus one misspelt key; placed beside it would need write access to
  # data/, so the copy lives here and the key is checked before any path is resolved.
  sed '0,/{/s//{ "camer": {},/' "$scene" >"$work/typo.json"
  grep -q '"camer"' "$work/typo.json" || fail "could not build the test scene"
  expect_failure render "$work/typo.json" -o "$work/typo.png" "${small[@]}"
  expect_one_line_error_naming camer
  [[ ! -e $work/typo.png ]] || fail "an image was written for a bad scene"
}

check_unknown_option() {
  expect_failure render "$scene" -o "$work/x.png" --no-such-option
  grep -qF -- "--no-such-option" "$work/stderr" || fail "the message does not name the option"
  [[ ! -e $work/x.png ]] || fail "an image was written despite a usage error"
}

check_missing_scene() {
  expect_failure render "$work/does-not-exist.json" -o "$work/x.png"
  expect_one_line_error_naming does-not-exist.json
}

check_malformed_set() {
  expect_failure render "$scene" -o "$work/x.png" --set image.width
  grep -qF "image.width" "$work/stderr" || fail "the message does not quote the malformed --set"
  expect_failure render "$scene" -o "$work/x.png" --set =64
  expect_failure render "$scene" -o "$work/x.png" --set image.width=wide
  expect_one_line_error_naming image.width
  expect_failure render "$scene" -o "$work/x.png" --set 'camera.eyes=[0,0,4]'
  expect_one_line_error_naming camera.eyes
  [[ ! -e $work/x.png ]] || fail "an image was written despite a bad --set"
}

check_bad_extension() {
  expect_failure render "$scene" -o "$work/image.jpg" "${small[@]}"
  expect_one_line_error_naming image.jpg
  [[ ! -e $work/image.jpg ]] || fail "image.jpg exists after a failed render"
  expect_no_leftovers "$work"
}

check_devices() {
  expect_success devices
  [[ $(grep -c . "$work/stdout") -ge 1 ]] || fail "tierflow devices printed no device"
}

check_help() {
  expect_success --help
  grep -q render "$work/stdout" || fail "--help does not mention render"
  expect_failure  # no subcommand is a usage error
}

cases=(render_png_exr unknown_scene_key unknown_option missing_scene malformed_set bad_extension devices help)
if [[ $case_name == all ]]; then
  for c in "${cases[@]}"; do "$0" "$tierflow" "$source_dir" "$3" "$c"; done
  exit 0
fi
declare -F "check_$case_name" >/dev/null || { echo "unknown case '$case_name'" >&2; exit 2; }
"check_$case_name"
echo "ok [$case_name]"
