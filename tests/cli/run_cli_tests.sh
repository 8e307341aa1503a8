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

check_shadow_map() {
  # The deep shadow map of the first light (see --help), next to the image.
  expect_success render "$scene" -o "$work/gi.png" --set image.width=32 --set image.height=32 \
    --set illumination=global --shadow-map "$work/out.exr"
  [[ -s $work/out.exr ]] || fail "no shadow map written"
  has_magic "$work/out.exr" 762f3101 || fail "out.exr is not an OpenEXR file"
  expect_no_leftovers "$work"
  # With local illumination there is no shadow map: a one-line error naming the option.
  expect_failure render "$scene" -o "$work/local.png" --set image.width=32 --set image.height=32 \
    --set illumination=local --shadow-map "$work/local.exr"
  expect_one_line_error_naming --shadow-map
  [[ ! -e $work/local.exr && ! -e $work/local.png ]] || fail "files were written despite the error"
}

check_pbvr_render() {
  # A procedural mesh by PBVR: no data to fetch.
  local pbvr_scene="$source_dir/data/scenes/pbvr-graded.json"
  local tiny=(--set image.width=32 --set image.height=32 --set mesh.cells=6 --set pbvr.p_max=20000)
  expect_success render "$pbvr_scene" -o "$work/pbvr.png" "${tiny[@]}" --stats "$work/stats.json"
  has_magic "$work/pbvr.png" 89504e470d0a1a0a || fail "pbvr.png is not a PNG"
  grep -qF "wrote $work/pbvr.png (32x32) in " "$work/stdout" || fail "no summary line on stdout"
  grep -q '"dispatcher"' "$work/stats.json" || fail "stats lack the dispatcher report"
  grep -q '"particles_generated"' "$work/stats.json" || fail "stats lack the PBVR counts"
  [[ ! -s $work/stderr ]] || fail "unexpected output on stderr"

  expect_failure render "$pbvr_scene" -o "$work/bad.png" "${tiny[@]}" --set pbvr.regrouping=sideways
  expect_one_line_error_naming pbvr.regrouping
  # A volume and a mesh: which one to render is ambiguous.
  expect_failure render "$pbvr_scene" -o "$work/bad.png" "${tiny[@]}" --set volume.procedural=sphere
  expect_one_line_error_naming "'volume' and 'mesh'"
  [[ ! -e $work/bad.png ]] || fail "an image was written for a bad scene"
}

# write_npy FILE DESCR SHAPE HEXDATA: a NumPy .npy (format 1.0) with the header padded so that
# the data starts on a 64-byte boundary, as numpy writes it.
write_npy() {
  local header="{'descr': '$2', 'fortran_order': False, 'shape': $3, }"
  local total=$(( (10 + ${#header} + 1 + 63) / 64 * 64 ))
  local padding=$(( total - 10 - ${#header} - 1 ))
  local length=$(( total - 10 ))
  {
    printf '\x93NUMPY\x01\x00'
    printf "\\x$(printf %02x $((length & 255)))\\x$(printf %02x $((length >> 8)))"
    printf '%s%*s\n' "$header" "$padding" ''
    printf "$(sed 's/../\\x&/g' <<<"$4")"
  } >"$1"
}

float32_zero=00000000
float32_one=0000803f
float32_half=0000003f

check_project_k() {
  # Two pixels, two labels. Zeros lie inside K (every constraint holds), so they come back unchanged.
  local zeros=""
  for _ in $(seq 12); do zeros+=$float32_zero; done
  write_npy "$work/zeros.npy" '<f4' '(2, 2, 3)' "$zeros"
  write_npy "$work/f.npy" '<f4' '(2,)' "$float32_half$float32_half"
  expect_success project-k "$work/zeros.npy" --data "$work/f.npy" --lambda 1 --nu 0.5 -o "$work/out.npy" \
    --method cpu --stats "$work/stats.json"
  cmp <(tail -c 48 "$work/zeros.npy") <(tail -c 48 "$work/out.npy") || fail "a point inside K moved"
  [[ -s $work/stats.json ]] || fail "no statistics written"

  # px = (1, 0) for both labels sums to 2 > nu: the projection must move it, on the device too.
  local outside=""
  for _ in 1 2 3 4; do outside+=$float32_one$float32_zero$float32_zero; done
  write_npy "$work/outside.npy" '<f4' '(2, 2, 3)' "$outside"
  expect_success project-k "$work/outside.npy" --data "$work/f.npy" --lambda 1 --nu 0.5 -o "$work/moved.npy"
  ! cmp -s <(tail -c 48 "$work/outside.npy") <(tail -c 48 "$work/moved.npy") || fail "a point outside K did not move"
}

check_project_k_bad_input() {
  write_npy "$work/f.npy" '<f4' '(2,)' "$float32_half$float32_half"
  local zeros=""
  for _ in $(seq 12); do zeros+=$float32_zero; done
  write_npy "$work/zeros.npy" '<f4' '(2, 2, 3)' "$zeros"
  write_npy "$work/no-labels.npy" '<f4' '(2, 0, 3)' ""
  expect_failure project-k "$work/no-labels.npy" --data "$work/f.npy" --lambda 1 --nu 1 -o "$work/x.npy"
  expect_one_line_error_naming no-labels.npy
  write_npy "$work/nan.npy" '<f4' '(2,)' "${float32_half}0000c07f"
  expect_failure project-k "$work/zeros.npy" --data "$work/nan.npy" --lambda 1 --nu 1 -o "$work/x.npy"
  expect_one_line_error_naming nan.npy
  write_npy "$work/ints.npy" '<i4' '(2,)' "0000000000000000"
  expect_failure project-k "$work/zeros.npy" --data "$work/ints.npy" --lambda 1 --nu 1 -o "$work/x.npy"
  expect_one_line_error_naming ints.npy
  head -c 70 "$work/zeros.npy" >"$work/truncated.npy"
  expect_failure project-k "$work/truncated.npy" --data "$work/f.npy" --lambda 1 --nu 1 -o "$work/x.npy"
  expect_one_line_error_naming truncated.npy
  expect_failure project-k "$work/zeros.npy" --data "$work/f.npy" --lambda 0 --nu 1 -o "$work/x.npy"
  grep -q -- "lambda" "$work/stderr" || fail "the message does not name --lambda"
  [[ ! -e $work/x.npy ]] || fail "an output was written for bad input"
}

cases=(render_png_exr unknown_scene_key unknown_option missing_scene malformed_set bad_extension devices help
       project_k project_k_bad_input shadow_map pbvr_render)
if [[ $case_name == all ]]; then
  for c in "${cases[@]}"; do "$0" "$tierflow" "$source_dir" "$3" "$c"; done
  exit 0
fi
declare -F "check_$case_name" >/dev/null || { echo "unknown case '$case_name'" >&2; exit 2; }
"check_$case_name"
echo "ok [$case_name]"
