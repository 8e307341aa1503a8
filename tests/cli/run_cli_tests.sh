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

# --executor resident gives the image of the host's loop, bit for bit, and --stats names the mode
# that ran (and, where the run fell back, why); an unknown mode is a usage error.
check_executor() {
  local scene_file
  for scene_file in "$scene" "$source_dir/data/scenes/pbvr-ablation-coarse.json"; do
    expect_success render "$scene_file" -o "$work/loop.png" "${small[@]}"
    expect_success render "$scene_file" -o "$work/resident.png" "${small[@]}" --executor resident --stats "$work/stats.json"
    cmp -s "$work/loop.png" "$work/resident.png" || fail "--executor resident changed the image of $scene_file"
    grep -q '"executor_mode": "\(resident\|generations\|mixed\)"' "$work/stats.json" || fail "stats lack executor_mode"
    if ! grep -q '"executor_mode": "resident"' "$work/stats.json"; then
      grep -q '"executor_note": ".' "$work/stats.json" || fail "a fallback from resident says not why"
    fi
  done
  expect_failure render "$scene" -o "$work/x.png" --executor sometimes
  expect_one_line_error_naming "--executor"
  [[ $status -eq 2 ]] || fail "a bad --executor exited $status, expected 2"
}

check_unknown_option() {
  expect_failure render "$scene" -o "$work/x.png" --no-such-option
  grep -qF -- "--no-such-option" "$work/stderr" || fail "the message does not name the option"
  # Issue 14, finding 10: a usage error is one "tierflow: error:" line too, with exit status 2.
  expect_one_line_error_naming "--no-such-option"
  [[ $status -eq 2 ]] || fail "a usage error exited $status, expected 2"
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

# Issue 14, finding 3: a device list naming nothing ("," or " , ") crashed render, bench and tune.
check_empty_device_list() {
  expect_failure render "$scene" "${small[@]}" -o "$work/none.png" --device ,
  expect_one_line_error_naming "names no device"
  [[ ! -e $work/none.png ]] || fail "an image was written"
  expect_failure bench --quick --suite dispatcher --out "$work/bench" --device ' , '
  expect_one_line_error_naming "names no device"
  expect_failure tune --quick -o "$work/tuning.json" --device ,
  expect_one_line_error_naming "names no device"
  TIERFLOW_DEVICE=, expect_failure render "$scene" "${small[@]}" -o "$work/none.png"
  expect_one_line_error_naming "names no device"
  expect_no_leftovers "$work"
}

# Issue 14, finding 8: a size the host cannot hold is refused with its name and size, never a bare
# std::bad_alloc (a procedural volume of 1024^3 took 12.7 GB), here under a 3 GB address-space limit.
check_host_memory() {
  if ldd "$tierflow" 2>/dev/null | grep -q libasan; then
    echo "skipped: AddressSanitizer reserves more address space than the limit"
    return
  fi
  (ulimit -v 3000000; "$tierflow" render "$scene" "${small[@]}" -o "$work/big.png" --set volume.procedural=sphere \
     --set volume.size=1024 >"$work/stdout" 2>"$work/stderr") && fail "a 1024^3 volume rendered under a 3 GB limit"
  expect_one_line_error_naming "'volume.size' 1024 (1024^3 samples) needs 4096 MiB of host memory"
  [[ ! -e $work/big.png ]] || fail "an image was written"
  expect_no_leftovers "$work"
  # A kernel build that runs out of memory (PoCL 3.1 lets the compiler's bad_alloc escape
  # clBuildProgram with the program locked) ends with one line, not a hang in clReleaseProgram:
  # an empty kernel cache forces the build. Where the build fits after all, the render succeeds.
  local status=0
  (ulimit -v 500000; POCL_CACHE_DIR="$work/empty-pocl-cache" timeout 300 "$tierflow" render "$scene" "${small[@]}" \
     -o "$work/limited.png" >"$work/stdout" 2>"$work/stderr") || status=$?
  [[ $status -ne 124 ]] || fail "the run under a 500 MB limit hung"
  if [[ $status -ne 0 ]]; then
    expect_one_line_error_naming "host memory"
    [[ ! -e $work/limited.png ]] || fail "an image was written by the failed run"
  fi
}

# Issue 14, finding 9: a side output that cannot be written (a folder in its place, or a file where
# its folder should be) fails the run, and a failed run leaves no output: not the image either.
check_failed_side_output() {
  mkdir -p "$work/folder.json" "$work/folder.png" "$work/folder.exr"
  touch "$work/file"
  local gi=(--set image.width=16 --set image.height=16 --set illumination=global)
  for side in "--stats $work/folder.json" "--trace $work/folder.json" "--stats $work/file/stats.json" \
              "--trace $work/file/trace.json" "--shadow-map $work/folder.exr"; do
    # A good side output beside the bad one must not be left either.
    local good=(--stats "$work/good.json")
    [[ $side == --stats* ]] && good=(--trace "$work/good.json")
    # shellcheck disable=SC2086  # $side is an option and its value
    expect_failure render "$scene" -o "$work/image.png" "${gi[@]}" "${good[@]}" $side
    expect_one_line_error_naming "${side#* }"
    [[ ! -e $work/image.png && ! -e $work/good.json ]] || fail "a failed run ($side) left an output"
  done
  local image="$source_dir/data/images/shapes-noisy.png"
  expect_failure mumford-shah "$image" -o "$work/ms.png" --labels 2 --iterations 2 --edges "$work/folder.png"
  expect_one_line_error_naming folder.png
  expect_failure mumford-shah "$image" -o "$work/ms.png" --labels 2 --iterations 2 --edges "$work/edges.png" \
    --stats "$work/file/stats.json"
  expect_one_line_error_naming file/stats.json
  [[ ! -e $work/ms.png && ! -e $work/edges.png ]] || fail "a failed mumford-shah left an output"
  write_npy "$work/f.npy" '<f4' '(1,)' "$float32_half"
  write_npy "$work/in.npy" '<f4' '(1, 1, 3)' "$float32_zero$float32_zero$float32_zero"
  expect_failure project-k "$work/in.npy" --data "$work/f.npy" --lambda 1 --nu 1 --method cpu -o "$work/out.npy" \
    --stats "$work/folder.json"
  expect_one_line_error_naming folder.json
  [[ ! -e $work/out.npy ]] || fail "a failed project-k left its output"
  expect_no_leftovers "$work"
}

# Issue 14, finding 9: an output that is an input (by any spelling, or through a link) is refused
# before any work, naming the option, and the input stays as it was.
check_output_over_input() {
  cp "$scene" "$work/scene.json"
  expect_failure render "$work/scene.json" -o "$work/x.png" "${small[@]}" --stats "$work/../${work##*/}/scene.json"
  expect_one_line_error_naming "--stats"
  cmp -s "$scene" "$work/scene.json" || fail "the scene was overwritten"
  expect_failure render "$work/scene.json" -o "$work/x.png" "${small[@]}" --stats "$work/x.png"
  expect_one_line_error_naming "--stats: $work/x.png is also the output -o"
  local image="$source_dir/data/images/shapes-noisy.png"
  cp "$image" "$work/in.png"
  ln -s in.png "$work/link.png"
  expect_failure mumford-shah "$work/in.png" -o "$work/link.png" --labels 2 --iterations 2
  expect_one_line_error_naming "-o: $work/link.png is the same file as the input"
  expect_failure mumford-shah "$work/in.png" -o "$work/x.png" --edges "$work/./in.png" --labels 2 --iterations 2
  expect_one_line_error_naming "--edges"
  cmp -s "$image" "$work/in.png" || fail "the input image was overwritten"
  write_npy "$work/f.npy" '<f4' '(1,)' "$float32_half"
  write_npy "$work/in.npy" '<f4' '(1, 1, 3)' "$float32_one$float32_zero$float32_zero"
  cp "$work/in.npy" "$work/copy.npy"
  expect_failure project-k "$work/in.npy" --data "$work/f.npy" --lambda 1 --nu 0.1 --method cpu -o "$work/./in.npy"
  expect_one_line_error_naming "-o: $work/./in.npy is the same file as the input"
  expect_failure project-k "$work/in.npy" --data "$work/f.npy" --lambda 1 --nu 0.1 --method cpu -o "$work/f.npy"
  expect_one_line_error_naming "is the same file as --data"
  cmp -s "$work/in.npy" "$work/copy.npy" || fail "the input .npy was overwritten"
  [[ ! -e $work/x.png ]] || fail "an output was written"
}

# Issue 14, finding 10: messages that name the real cause, in one line.
check_messages() {
  expect_failure render "$scene" "${small[@]}" -o "$work/x.png" --set 'camera.eye=[1e308,0,1e308]'
  expect_one_line_error_naming "overflows"
  grep -qF "camera.up" "$work/stderr" && fail "an eye at 1e308 was blamed on camera.up"
  printf '<?xml version="1.0"?>\n<VTKFile type="ImageData" version="0.1">\n<ImageData WholeExtent="0 99 0 99 0 99" Origin="0 0 0" Spacing="1 1 1">\n<Piece Extent="0 99 0 99 0 99"></Piece></ImageData></VTKFile>\n' >"$work/empty.vti"
  expect_failure render "$scene" "${small[@]}" -o "$work/x.png" --set "volume=$work/empty.vti"
  expect_one_line_error_naming "empty.vti: no point data"
  write_npy "$work/f.npy" '<f4' '(1,)' "$float32_half"
  write_npy "$work/in.npy" '<f4' '(1, 1, 3)' "$float32_zero$float32_zero$float32_zero"
  for option in --sparse-first-capacity --sparse-growth; do
    expect_failure project-k "$work/in.npy" --data "$work/f.npy" --lambda 1 --nu 1 -o "$work/x.npy" "$option" -1
    expect_one_line_error_naming "$option: must not be negative"
    [[ $status -eq 2 ]] || fail "$option -1 exited $status, expected 2 (a usage error)"
  done
  [[ ! -e $work/x.png && ! -e $work/x.npy ]] || fail "an output was written"
}

# Issue 14, finding 10: a bad file of each VTK-read format is one error line; nothing VTK, MetaIO
# or vtkLogger prints reaches stderr besides it.
check_vtk_messages() {
  local volumes=() meshes=()
  printf '<?xml version="1.0"?>\n<VTKFile type="ImageData" version="0.1"><ImageData WholeExtent="0 1 0 1 0 1" Origin="0 0 0" Spacing="1 1 1"><Piece Extent="0 1 0 1 0 1"><PointData Scalars="s"><DataArray type="Float32" Name="s" format="binary">@@@@</DataArray></PointData></Piece></ImageData></VTKFile>\n' >"$work/binary.vti"
  printf '<?xml version="1.0"?>\n<VTKFile type="ImageData" version="0.1"><ImageData WholeExtent="0 1 0 1 0 1" Origin="0 0 0" Spacing="1 1 1"><Piece Extent="0 1 0 1 0 1"><PointData Scalars="s"><DataArray type="Float32" Name="s" format="ascii">1 2 3</DataArray></PointData></Piece></ImageData></VTKFile>\n' >"$work/short.vti"
  printf '# vtk DataFile Version 3.0\nx\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS 2 2 2\nSPACING 1 1 1\nORIGIN 0 0 0\nPOINT_DATA 8\nSCALARS s float\nLOOKUP_TABLE default\n1 2 3 x\n' >"$work/short.vtk"
  printf 'ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementType = MET_FLOAT\nElementDataFile = missing.raw\n' >"$work/missing.mhd"
  head -c 400 /dev/zero | tr '\0' 'x' | gzip >"$work/garbage.nii.gz"
  volumes+=(binary.vti short.vti short.vtk missing.mhd garbage.nii.gz)
  printf 'garbage' >"$work/garbage.vtu"
  printf '<?xml version="1.0"?>\n<VTKFile type="UnstructuredGrid" version="0.1"><UnstructuredGrid><Piece NumberOfPoints="4" NumberOfCells="1"><Points><DataArray type="Float32" NumberOfComponents="3" format="ascii">0 0 0 1 0</DataArray></Points><Cells><DataArray type="Int32" Name="connectivity" format="ascii">0 1 2 3</DataArray><DataArray type="Int32" Name="offsets" format="ascii">4</DataArray><DataArray type="UInt8" Name="types" format="ascii">10</DataArray></Cells></Piece></UnstructuredGrid></VTKFile>\n' >"$work/short.vtu"
  # The legacy reader's ASCII parsing warns through vtkGenericWarningMacro and vtkLogger.
  printf '# vtk DataFile Version 3.0\nx\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 4 float\n0 0 0 1 0 0 0 1 0 0 0 q\nCELLS 1 5\n4 0 1 2 3\nCELL_TYPES 1\n10\nPOINT_DATA 4\nSCALARS s float\nLOOKUP_TABLE default\n1 2 3 4\n' >"$work/letter.vtk"
  meshes+=(garbage.vtu short.vtu letter.vtk)
  for file in "${volumes[@]}"; do
    expect_failure render "$scene" "${small[@]}" -o "$work/x.png" --set "volume=$work/$file"
    expect_one_line_error_naming "$file"
  done
  local pbvr_scene="$source_dir/data/scenes/pbvr-graded.json"
  for file in "${meshes[@]}"; do
    expect_failure render "$pbvr_scene" "${small[@]}" -o "$work/x.png" --set "mesh=$work/$file"
    expect_one_line_error_naming "$file"
  done
  [[ ! -e $work/x.png ]] || fail "an image was written for a bad file"
}

# Issue 14, finding 11: what a scene may cost is bounded by default, each refusal naming the key
# and the limit; --no-cost-limit lifts the limits for a user who means it.
check_cost_limits() {
  local pbvr_scene="$source_dir/data/scenes/pbvr-graded.json"
  expect_failure render "$pbvr_scene" "${small[@]}" -o "$work/x.png" --set pbvr.p_max=1e12
  expect_one_line_error_naming "'pbvr.p_max' 1000000000000 exceeds the cost limit of 200000000"
  expect_failure render "$pbvr_scene" "${small[@]}" -o "$work/x.png" --set pbvr.repetitions=100000
  expect_one_line_error_naming "'pbvr.repetitions' 100000 exceeds the cost limit of 1000"
  expect_failure render "$scene" -o "$work/x.png" --set image.width=16384 --set image.height=16384
  expect_one_line_error_naming "'image' width x height / 'step'"
  local lights=()
  for i in $(seq 0 16); do lights+=(--set "lights.$i={\"direction\": [0, 0, 1]}"); done
  expect_failure render "$scene" "${small[@]}" -o "$work/x.png" "${lights[@]}"
  expect_one_line_error_naming "'lights' has 17 lights, which exceeds the cost limit of 16"
  [[ ! -e $work/x.png ]] || fail "an image was written beyond a limit"
  expect_success render "$scene" --set image.width=16 --set image.height=16 -o "$work/x.png" "${lights[@]}" --no-cost-limit
  [[ -s $work/x.png ]] || fail "--no-cost-limit did not render"
}

# Tier one over two PoCL devices of different speed (issue 7): `--device all` splits the frame,
# and the image is the one a single device renders.
check_multi_device() {
  export POCL_DEVICES="pthread basic"
  expect_success render "$scene" "${small[@]}" --device all -o "$work/all.png" --stats "$work/all.json"
  grep -q '"basic-' "$work/all.json" || fail "the statistics do not list the basic device"
  grep -q '"pthread-' "$work/all.json" || fail "the statistics do not list the pthread device"
  expect_success render "$scene" "${small[@]}" --device pthread -o "$work/one.png"
  cmp -s "$work/all.png" "$work/one.png" || fail "two devices rendered another image than one"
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

check_tetrahedralize() {
  # The committed coarse ablation grid renders; the MRI head (when fetched) splits into a mesh
  # that renders too; bad input is a one-line error and writes nothing.
  expect_success render "$source_dir/data/scenes/pbvr-ablation-coarse.json" -o "$work/coarse.png" \
    --set image.width=24 --set image.height=24 --set pbvr.p_max=20000
  has_magic "$work/coarse.png" 89504e470d0a1a0a || fail "coarse.png is not a PNG"
  local volume="$source_dir/data/volumes/brainsmall.den"
  if [[ -f $volume ]]; then
    expect_success tetrahedralize "$volume" -o "$work/head.vtu" --stride 8 --max-cells 3000
    grep -qF "wrote $work/head.vtu: " "$work/stdout" || fail "no summary line on stdout"
    [[ -s $work/head.vtu ]] || fail "no mesh written"
    expect_success render "$source_dir/data/scenes/pbvr-head.json" -o "$work/head.png" --set "mesh=$work/head.vtu" \
      --set image.width=24 --set image.height=24 --set pbvr.p_max=20000
  fi
  expect_failure tetrahedralize "$work/missing.den" -o "$work/bad.vtu"
  expect_one_line_error_naming missing.den
  expect_failure tetrahedralize "$volume" -o "$work/bad.png"
  expect_one_line_error_naming bad.png
  expect_failure tetrahedralize "$volume" -o "$work/bad.vtu" --stride 0
  expect_one_line_error_naming --stride
  [[ ! -e $work/bad.vtu && ! -e $work/bad.png ]] || fail "a mesh was written for bad input"
}

check_pbvr_mesh_convert() {
  # data/pbvr_mesh_convert.py on tiny inputs of both kinds (gmsh's ASCII VTK with its extra
  # line and triangle cells, a DOLFIN XML mesh), each read back by `tierflow render`.
  command -v python3 >/dev/null 2>&1 || { echo "python3 not installed; skipped"; return 0; }
  local convert="$source_dir/data/pbvr_mesh_convert.py"
  cat >"$work/gmsh.vtk" <<'VTK'
# vtk DataFile Version 2.0
gmsh-like, 5 points
ASCII
DATASET UNSTRUCTURED_GRID
POINTS 5 double
0 0 0
1 0 0
0 1 0
0 0 1
1 1 1
CELLS 4 17
2 0 1
3 0 1 2
4 0 1 2 3
4 1 2 3 4
CELL_TYPES 4
3
5
10
10
VTK
  python3 "$convert" gmsh-ablation "$work/gmsh.vtk" "$work/tiny.vtk" 2>"$work/convert.log" || fail "gmsh conversion failed: $(cat "$work/convert.log")"
  grep -qF "(2 tetrahedra)" "$work/convert.log" || fail "the line and triangle cells were not dropped"
  local scene="$source_dir/data/scenes/pbvr-ablation-coarse.json"
  local tiny=(--set image.width=16 --set image.height=16 --set pbvr.p_max=2000)
  expect_success render "$scene" -o "$work/tiny.png" --set "mesh=$work/tiny.vtk" "${tiny[@]}"
  cat >"$work/mesh.xml" <<'XML'
<?xml version="1.0"?>
<dolfin xmlns:dolfin="http://www.fenicsproject.org">
  <mesh celltype="tetrahedron" dim="3">
    <vertices size="4">
      <vertex index="0" x="0" y="0" z="0" />
      <vertex index="1" x="2" y="0" z="0" />
      <vertex index="2" x="0" y="2" z="0" />
      <vertex index="3" x="0" y="0" z="2" />
    </vertices>
    <cells size="1">
      <tetrahedron index="0" v0="0" v1="1" v2="2" v3="3" />
    </cells>
  </mesh>
</dolfin>
XML
  gzip -kf "$work/mesh.xml"
  python3 "$convert" dolfin "$work/mesh.xml.gz" "$work/dolfin.vtk" 2>"$work/convert.log" || fail "DOLFIN conversion failed: $(cat "$work/convert.log")"
  expect_success render "$scene" -o "$work/dolfin.png" --set "mesh=$work/dolfin.vtk" "${tiny[@]}"
  # Bad input: one line naming the file, no output.
  printf 'not a mesh' >"$work/bad.xml"
  if python3 "$convert" dolfin "$work/bad.xml" "$work/bad.vtk" 2>"$work/convert.log"; then fail "a bad mesh converted"; fi
  [[ $(wc -l <"$work/convert.log") -eq 1 ]] && grep -qF "bad.xml" "$work/convert.log" || fail "no one-line error naming bad.xml"
  [[ ! -e $work/bad.vtk ]] || fail "a partial mesh was left"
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

# tierflow mumford-shah on the small noisy test image: a result of the input's size and depth, an
# edge image, statistics with residuals; gray 16-bit and colour inputs keep their format.
check_mumford_shah() {
  local images="$source_dir/data/images"
  expect_success mumford-shah "$images/shapes-noisy.png" -o "$work/out.png" --edges "$work/edges.png" \
    --labels 8 --iterations 300 --stats "$work/stats.json"
  grep -q '^wrote ' "$work/stdout" || fail "no 'wrote' line"
  for f in out.png edges.png; do
    [[ $(head -c 4 "$work/$f" | od -An -tx1 | tr -d ' \n') == 89504e47 ]] || fail "$f is not a PNG"
  done
  grep -q '"residuals"' "$work/stats.json" || fail "no residuals in the statistics"
  grep -q '"primal"' "$work/stats.json" || fail "no primal residual in the statistics"
  expect_success mumford-shah "$images/shapes-noisy-16bit.png" -o "$work/out16.png" --labels 8 --iterations 200
  # IHDR bit depth (byte 25) stays 16.
  [[ $(od -An -tu1 -j24 -N1 "$work/out16.png" | tr -d ' ') == 16 ]] || fail "the 16-bit input did not give 16 bits"
  expect_success mumford-shah "$images/shapes-noisy-rgb.png" -o "$work/rgb.png" --labels 8 --iterations 100 --method device
  [[ $(od -An -tu1 -j25 -N1 "$work/rgb.png" | tr -d ' ') == 2 ]] || fail "the colour input did not give RGB"
  # The Lagrange-multiplier formulation (a cross-check) through the same command.
  expect_success mumford-shah "$images/shapes-noisy-16bit.png" -o "$work/lagrange.png" --labels 4 --iterations 50 \
    --method lagrange --stats "$work/lagrange.json"
  grep -q '"method": *"lagrange"' "$work/lagrange.json" || fail "the statistics do not name the lagrange method"
}

check_mumford_shah_bad_input() {
  local image="$source_dir/data/images/shapes-noisy.png"
  expect_failure mumford-shah "$work/missing.png" -o "$work/x.png"
  expect_one_line_error_naming missing.png
  expect_failure mumford-shah "$image" -o "$work/x.png" --labels 0
  expect_one_line_error_naming --labels
  expect_failure mumford-shah "$image" -o "$work/x.png" --lambda -1
  expect_one_line_error_naming --lambda
  expect_failure mumford-shah "$image" -o "$work/x.png" --method magic
  expect_one_line_error_naming --method
  expect_failure mumford-shah "$image" -o "$work/x.jpg"
  expect_one_line_error_naming x.jpg
  expect_failure mumford-shah "$image" -o "$work/x.png" --no-such-option
  [[ $status -eq 2 ]] || fail "an unknown option exited $status, expected 2"
  grep -qF -- "--no-such-option" "$work/stderr" || fail "the message does not name the option"
  # Issue 14, finding 10: a usage error is one "tierflow: error:" line too, with exit status 2.
  expect_one_line_error_naming "--no-such-option"
  [[ $status -eq 2 ]] || fail "a usage error exited $status, expected 2"
  [[ ! -e $work/x.png && ! -e $work/x.jpg ]] || fail "an output was written for bad input"
}

# tierflow tune: a quick tune writes this device's entry with every key, keeping the table's other
# entries; the table it wrote is read back by the next run; bad tables are one-line errors.
tuning_keys=(dispatcher.pipeline_depth illumination.pixels_per_package illumination.group_size raycast.tile_size
             raycast.samples_per_package raycast.cached_gradients raycast.packet_width pbvr.chunk_particles
             dykstra.sweeps_per_package)
check_tune() {
  cat >"$work/table.json" <<'JSON'
{"entries": [{"default": true, "values": {"raycast.tile_size": 4}},
             {"device": "some other device", "values": {"pbvr.chunk_particles": 77}}]}
JSON
  TIERFLOW_TUNING="$work/table.json" expect_success tune --quick --scene "$scene" -o "$work/table.json"
  local device
  device=$(sed -n 's/^wrote .*: entry "\(.*\)" (9 keys)$/\1/p' "$work/stdout")
  [[ -n $device ]] || fail "tune did not report the entry it wrote"
  grep -qF "\"device\": \"$device\"" "$work/table.json" || fail "no entry for '$device'"
  grep -qF '"some other device"' "$work/table.json" || fail "the other device's entry was lost"
  grep -qF '"pbvr.chunk_particles": 77' "$work/table.json" || fail "the other device's value was lost"
  for key in "${tuning_keys[@]}"; do
    [[ $(grep -cF "\"$key\"" "$work/table.json") -ge 1 ]] || fail "key $key missing"
  done
  # Each value is one of the quick candidates.
  grep -qE '"raycast.tile_size": (4|8)' "$work/table.json" || fail "tile size not a candidate"
  grep -qE '"dispatcher.pipeline_depth": (1|4)' "$work/table.json" || fail "pipeline depth not a candidate"
  TIERFLOW_TUNING="$work/table.json" expect_success tune --quick --scene "$scene" -o "$work/second.json"
  [[ -s $work/second.json ]] || fail "the second tune wrote nothing"
}

# tierflow tune --budget-scene keeps a scene's budget curve beside the tuning table; a budgeted
# render then chooses from it instead of measuring (--stats names the file); without it the curve
# is measured; a malformed curve file is a one-line error naming it, and no image is written.
check_budget_curve() {
  mkdir -p "$work/tuning"
  cp "$source_dir/data/tuning/default.json" "$work/tuning/"
  sed -e 's|"../transfer-functions/|"'"$source_dir"'/data/transfer-functions/|' \
      -e 's|"width": 512, "height": 512|"width": 64, "height": 64|' "$scene" >"$work/small.json"
  TIERFLOW_TUNING="$work/tuning" expect_success tune --budget-scene "$work/small.json"
  local curves
  curves=$(ls "$work"/tuning/budget-curves/*.json)
  [[ -s $curves ]] || fail "tune --budget-scene wrote no curve file"
  grep -qF '"key": "local 64x64 ' "$curves" || fail "the curve file lacks the scene's key"
  grep -qF '"level": {}' "$curves" || fail "the curve lacks the scene's own level"
  TIERFLOW_TUNING="$work/tuning" expect_success render "$work/small.json" -o "$work/kept.png" --budget 2s --stats "$work/kept.json"
  grep -qF "\"curve_source\": \"$curves\"" "$work/kept.json" || fail "the budgeted render did not use the kept curve"
  # Another image size is another curve: measured.
  TIERFLOW_TUNING="$work/tuning" expect_success render "$work/small.json" -o "$work/other.png" --budget 2s \
    --set image.width=48 --stats "$work/other.json"
  grep -qF '"curve_source": "measured"' "$work/other.json" || fail "a curve of another size was not measured"
  printf '{"device": "x", "curves": [' >"$work/tuning/budget-curves/broken.json"
  TIERFLOW_TUNING="$work/tuning" expect_failure render "$work/small.json" -o "$work/broken.png" --budget 2s
  expect_one_line_error_naming broken.json
  [[ ! -e $work/broken.png ]] || fail "an image was written despite the broken curve file"
}

check_tune_bad_table() {
  printf '{"entries": [{"default": true, "values": {"raycast.tile_size": 8}' >"$work/truncated.json"
  TIERFLOW_TUNING="$work/truncated.json" expect_failure tune --quick --scene "$scene" -o "$work/out.json"
  expect_one_line_error_naming truncated.json
  printf '{"entries": [{"default": true, "values": {"raycast.tiles": 8}}]}' >"$work/unknown.json"
  TIERFLOW_TUNING="$work/unknown.json" expect_failure tune --quick --scene "$scene" -o "$work/out.json"
  expect_one_line_error_naming "unknown.json: entries.0.values: unknown tuning key 'raycast.tiles'"
  TIERFLOW_TUNING="$work/absent.json" expect_failure tune --quick --scene "$scene" -o "$work/out.json"
  expect_one_line_error_naming absent.json
  expect_failure tune --quick --scene "$scene" -o "$work/out.txt"
  expect_one_line_error_naming out.txt
  [[ ! -e $work/out.json && ! -e $work/out.txt ]] || fail "a table was written for bad input"
}

# tierflow bench --quick: every suite reports, result files carry the metadata, and the
# speed-for-accuracy curve has less error at the finest step than at the coarsest.
check_bench_quick() {
  expect_success bench --quick --scene "$scene" --out "$work/bench"
  for suite in dispatcher illumination pbvr dykstra raycast starpu vtk; do
    grep -q "^== $suite: " "$work/stdout" || fail "suite $suite did not report"
    grep -qF "\"suite\": \"$suite\"" "$work/bench/bench.json" || fail "bench.json lacks $suite"
  done
  for file in dispatcher.generation_cost dispatcher.emission_rate raycast.layouts raycast.step_accuracy; do
    [[ -s $work/bench/$file.csv ]] || fail "$file.csv missing"
    for field in device driver device_version build_type git_revision; do
      grep -q "^# $field: ." "$work/bench/$file.csv" || fail "$file.csv lacks '$field'"
    done
  done
  grep -q '"driver"' "$work/bench/raycast.json" || fail "raycast.json lacks the driver"
  # Every algorithm's warm frames, side by side in one file.
  check_frames_csv "$work/bench/bench.frames.csv" 5
  for suite in dispatcher illumination pbvr dykstra raycast; do
    grep -q "^$suite," "$work/bench/bench.frames.csv" || fail "bench.frames.csv lacks the frames of $suite"
  done
  local finest coarsest
  finest=$(awk -F, '!/^#/ && $1 ~ /^[0-9.]+$/ {print $4; exit}' "$work/bench/raycast.step_accuracy.csv")
  coarsest=$(awk -F, '!/^#/ && $1 ~ /^[0-9.]+$/ {last=$4} END {print last}' "$work/bench/raycast.step_accuracy.csv")
  awk -v f="$finest" -v c="$coarsest" 'BEGIN {exit !(f >= 0 && c > f)}' ||
    fail "step error not larger at the coarsest step ($coarsest) than at the finest ($finest)"
  if grep -q '^== starpu: ok' "$work/stdout"; then
    [[ $(grep -c '^independent\|^"fan-out\|^fan-out' "$work/bench/starpu.peer_tasks.csv") -eq 4 ]] ||
      fail "starpu table lacks its four rows"
  fi
}

check_bench_bad_suite() {
  expect_failure bench --quick --suite dispatcher,nope --out "$work/bench"
  expect_one_line_error_naming "--suite: unknown suite 'nope'"
  [[ ! -e $work/bench ]] || fail "results were written for bad input"
}

# check_frames_csv FILE MIN_ROWS: a "frames" CSV (tools/bench/bench_report.h framesTable) has
# frame_ms, kernel_ms, gpu_busy and executor_mode, at least MIN_ROWS rows, and in each row
# frame >= kernel >= 0, gpu_busy = kernel / frame and an executor mode named.
check_frames_csv() {
  [[ -s $1 ]] || fail "${1##*/} missing"
  awk -F, -v min="$2" -v file="${1##*/}" '
    /^#/ || NF == 0 { next }
    !header { for (i = 1; i <= NF; ++i) col[$i] = i; header = 1
              if (!col["frame_ms"] || !col["kernel_ms"] || !col["gpu_busy"] || !col["executor_mode"]) {
                print file ": lacks frame_ms, kernel_ms, gpu_busy or executor_mode"; exit 1 }
              next }
    { f = $col["frame_ms"] + 0; k = $col["kernel_ms"] + 0; b = $col["gpu_busy"] + 0; ++rows
      if (!(f >= k && k >= 0)) { print file ": row " rows ": frame " f " < kernel " k " or kernel < 0"; exit 1 }
      if (f > 0 && (b - k / f > 1e-6 || k / f - b > 1e-6)) { print file ": row " rows ": gpu_busy " b " != " k / f; exit 1 }
      if ($col["executor_mode"] == "") { print file ": row " rows ": no executor mode"; exit 1 } }
    END { if (!header) exit 1; if (rows < min) { print file ": " rows " rows, expected at least " min; exit 1 } }
  ' "$1" >"$work/frames_check" || fail "$(cat "$work/frames_check")"
}

# tools/bench/plot_bench.py on the --quick output: a curve per table and per family of warm
# frames, each PNG written and non-empty; the frames of both suites in their CSV and JSON files.
# Skipped (77) without matplotlib.
check_bench_plot() {
  local python=""
  for candidate in python3 /usr/bin/python3; do
    if "$candidate" -c 'import matplotlib' >/dev/null 2>&1; then python=$candidate; break; fi
  done
  if [[ -z $python ]]; then echo "skipped: no python3 with matplotlib (apt-get install python3-matplotlib)"; exit 77; fi
  expect_success bench --quick --suite dispatcher,raycast --scene "$scene" --out "$work/bench"
  # --quick: chains of 11, 101 and 201 generations and two trees at pipeline depths 1 and 4,
  # tiles and rays at two image sizes.
  check_frames_csv "$work/bench/dispatcher.frames.csv" 10
  check_frames_csv "$work/bench/raycast.frames.csv" 4
  check_frames_csv "$work/bench/bench.frames.csv" 14
  grep -q '^dispatcher,dependent chain,pipeline depth 4,generations,201,' "$work/bench/bench.frames.csv" ||
    fail "bench.frames.csv lacks the chain of 201 generations at pipeline depth 4"
  "$python" - "$work/bench" >"$work/stdout" 2>"$work/stderr" <<'PYTHON' || fail "bench.json or dispatcher.json lacks the frames or the launch floor"
import json, sys
folder = sys.argv[1]
frames = json.load(open(folder + "/bench.json"))["frames"]
assert {row["suite"] for row in frames} == {"dispatcher", "raycast"}, frames
for row in frames:
    assert row["frame_ms"] >= row["kernel_ms"] >= 0 and row["executor_mode"], row
assert json.load(open(folder + "/dispatcher.json"))["extra"]["launch_floor_us"] > 0
PYTHON
  "$python" "$source_dir/tools/bench/plot_bench.py" "$work/bench" -o "$work/plots" >"$work/stdout" 2>"$work/stderr" ||
    fail "plot_bench.py failed"
  for plot in raycast.step_accuracy raycast.layouts dispatcher.generation_cost dispatcher.emission_rate \
              dispatcher.frames.dependent-chain dispatcher.frames.fan-out-tree raycast.frames.local-ray-caster; do
    [[ -s $work/plots/$plot.png ]] || fail "$plot.png missing or empty"
    [[ $(head -c 4 "$work/plots/$plot.png" | od -An -tx1 | tr -d ' \n') == 89504e47 ]] || fail "$plot.png is not a PNG"
  done
}

# tierflow view refuses bad input before serving: one line, non-zero exit, no server left behind.
check_view_bad_input() {
  expect_failure view "$work/none.json"
  expect_one_line_error_naming "none.json: scene file not found"
  expect_failure view "$scene" --port 70000
  [[ $status -eq 2 ]] || fail "--port 70000 exited $status, expected 2 (usage)"
  expect_failure view "$scene" --budget -5
  expect_one_line_error_naming "--budget"
  # 203.0.113.7 is TEST-NET-3: never an address of this machine, so binding fails.
  expect_failure view "$scene" --port 0 --listen 203.0.113.7
  expect_one_line_error_naming "--listen 203.0.113.7"
  printf '{"volume": {"procedural": "sphere"}, "transfer_function": "%s", "zoom": 2}\n' \
    "$source_dir/data/transfer-functions/grey-ramp.json" >"$work/bad.json"
  expect_failure view "$work/bad.json" --port 0
  expect_one_line_error_naming "zoom"
}

cases=(render_png_exr unknown_scene_key unknown_option missing_scene malformed_set bad_extension devices help empty_device_list host_memory
       project_k project_k_bad_input mumford_shah mumford_shah_bad_input shadow_map pbvr_render tetrahedralize pbvr_mesh_convert multi_device
       tune tune_bad_table bench_quick bench_bad_suite bench_plot executor view_bad_input)
if [[ $case_name == all ]]; then
  for c in "${cases[@]}"; do "$0" "$tierflow" "$source_dir" "$3" "$c"; done
  exit 0
fi
declare -F "check_$case_name" >/dev/null || { echo "unknown case '$case_name'" >&2; exit 2; }
"check_$case_name"
echo "ok [$case_name]"
