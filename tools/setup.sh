#!/usr/bin/env bash
# tierflow's own set-up on Debian 12: installs what is missing, builds, renders or tests.
#
#   tools/setup.sh render    deps + build, then render data/scenes/default.json to out/default.{png,exr}
#   tools/setup.sh test      deps + build, then ctest on PoCL (TIERFLOW_DEVICE=cpu unless set), then
#                            every fuzz target on 1000 inputs from a fixed seed (TIERFLOW_TEST_FUZZ_RUNS; 0 skips), build-fuzz/
#   tools/setup.sh deps      install missing Debian packages only (quiet when all are there)
#   tools/setup.sh build     deps + Release build into build/
#   tools/setup.sh sanitize  deps + Debug build with -fsanitize=address,undefined into build-asan/, then ctest
#   tools/setup.sh bench     deps + the benchmark peers (StarPU, xvfb, matplotlib) + build, then tierflow bench
#   tools/setup.sh fuzz [S]  deps + clang-15 + the libFuzzer targets into build-fuzz/, each run S seconds
#                            (default 600) from a copy of tests/fuzz/corpus; results in out/fuzz/
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

packages=(
  cmake g++ make pkg-config
  ocl-icd-opencl-dev opencl-headers pocl-opencl-icd clinfo
  libglm-dev libopenexr-dev libvtk9-dev doctest-dev nlohmann-json3-dev libcli11-dev
  libpng-dev libfmt-dev libvolpack1-dev zlib1g-dev
  libcpp-httplib-dev libturbojpeg0-dev
  libopenmpi-dev openmpi-bin  # TIERFLOW_MPI: tierflow render under mpirun, and its ctest cases
)
# Only for `bench`: StarPU (the dispatcher suite's peer), an X server for VTK's ray caster (the
# ray-casting peer; Debian's VTK renders only through X), matplotlib for tools/bench/plot_bench.py,
# gmsh and python3 for data/make-pbvr-meshes.sh (the PBVR benchmark grids).
bench_packages=(libstarpu-dev xvfb xauth python3-matplotlib gmsh python3)
# For `fuzz` and `test`: libFuzzer needs clang 15 (Debian 12's default clang 14 lacks
# std::source_location); its runtime (libclang_rt.fuzzer) is in libclang-common-15-dev.
fuzz_packages=(clang-15 libclang-common-15-dev)
# For `test`: matplotlib, so that the cli.bench_plot case draws its plots instead of skipping;
# chromium and python3-websocket, so that view.browser drives `tierflow view`'s page headless.
# python3-vtk9, so that the mpi.cli cases write a partitioned .pvtu with data/make-pvtu.py.
test_packages=(python3-matplotlib chromium python3-websocket python3-vtk9)
extra_packages=()

jobs="$(nproc 2>/dev/null || echo 2)"

say() { echo "setup: $*" >&2; }
die() { echo "setup: error: $*" >&2; exit 1; }

installed() {
  dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q "install ok installed"
}

deps() {
  command -v dpkg-query >/dev/null 2>&1 || die "dpkg-query not found: this script expects Debian 12 (install the packages listed in it by hand elsewhere)"
  local missing=() pkg
  for pkg in "${packages[@]}" "${extra_packages[@]}"; do
    installed "$pkg" || missing+=("$pkg")
  done
  if [[ ${#missing[@]} -eq 0 ]]; then
    return 0
  fi

  local as_root=()
  if [[ $(id -u) -ne 0 ]]; then
    command -v sudo >/dev/null 2>&1 ||
      die "missing packages (${missing[*]}); run as root or install sudo"
    as_root=(sudo)
  fi
  say "installing ${missing[*]}"
  "${as_root[@]}" env DEBIAN_FRONTEND=noninteractive apt-get update -q
  "${as_root[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${missing[@]}"
}

# configure_and_build DIR [cmake options...]
configure_and_build() {
  local dir="$1"
  shift
  cmake -S "$root" -B "$dir" "$@"
  cmake --build "$dir" -j"$jobs"
}

build() {
  configure_and_build build -DCMAKE_BUILD_TYPE=Release
}

run_ctest() {
  # The suite runs on PoCL's CPU device; a GPU can be chosen by setting TIERFLOW_DEVICE.
  export TIERFLOW_DEVICE="${TIERFLOW_DEVICE:-cpu}"
  ctest --test-dir "$1" --output-on-failure -j"$jobs"
}

render() {
  data/fetch-volumes.sh
  mkdir -p out
  build/tools/tierflow render data/scenes/default.json -o out/default.png
  build/tools/tierflow render data/scenes/default.json -o out/default.exr
}

bench() {
  data/fetch-volumes.sh
  # Reconfigure so that CMake finds StarPU if it was installed just now.
  configure_and_build build -DCMAKE_BUILD_TYPE=Release
  build/tools/tierflow bench --out out/bench
  /usr/bin/python3 tools/bench/plot_bench.py out/bench -o out/bench/plots
}

sanitize() {
  configure_and_build build-asan -DCMAKE_BUILD_TYPE=Debug -DTIERFLOW_SANITIZE=ON
  # OpenCL ICD loaders and drivers (PoCL included) keep allocations alive until exit by
  # design, so LeakSanitizer reports them on every run; address and UB checks stay on.
  export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=0}"
  export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
  run_ctest build-asan
}

# The fuzz targets only (tools/fuzz/), Debug with ASan and UBSan; the tests are the regular build's.
fuzz_build() {
  cmake -S "$root" -B build-fuzz -DCMAKE_BUILD_TYPE=Debug -DTIERFLOW_FUZZ=ON -DTIERFLOW_BUILD_TESTS=OFF \
    -DCMAKE_C_COMPILER=clang-15 -DCMAKE_CXX_COMPILER=clang++-15
  cmake --build build-fuzz -j"$jobs" --target fuzz_targets
}

# fuzz_run SECONDS OUT_DIR: every target at once, as many running as there are cores.
fuzz_run() {
  FUZZ_JOBS="$jobs" tests/fuzz/run_all.sh build-fuzz "$1" "$2"
}

fuzz() {
  local seconds="${1:-600}"
  [[ $seconds =~ ^[0-9]+$ && $seconds -gt 0 ]] || die "fuzz: SECONDS must be a positive integer, not '$seconds'"
  fuzz_build
  fuzz_run "$seconds" out/fuzz
}

# CI's short run: seconds per target, enough to replay the seed corpus and mutate it a little.
# CI's short run: 1000 inputs per target from a fixed seed (run_all.sh's FUZZ_RUNS), the same
# inputs every run, so CI fails on a regression, never on a new finding of a random search; the
# open-ended search is `tools/setup.sh fuzz`. TIERFLOW_TEST_FUZZ_RUNS=0 skips it.
test_fuzz() {
  local runs="${TIERFLOW_TEST_FUZZ_RUNS:-1000}"
  [[ $runs == 0 ]] && return 0
  fuzz_build
  FUZZ_RUNS="$runs" fuzz_run 600 build-fuzz/fuzz-ci
}

usage() {
  sed -n '2,12p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//' >&2
  exit "${1:-2}"
}

[[ $# -eq 1 || ( $# -eq 2 && $1 == fuzz ) ]] || usage
case "$1" in
  deps) deps ;;
  build) deps; build ;;
  render) deps; build; render ;;
  test) extra_packages=("${fuzz_packages[@]}" "${test_packages[@]}"); deps; build; run_ctest build; test_fuzz ;;
  sanitize) deps; sanitize ;;
  bench) extra_packages=("${bench_packages[@]}"); deps; bench ;;
  fuzz) extra_packages=("${fuzz_packages[@]}"); deps; fuzz "${2:-600}" ;;
  -h | --help) usage 0 ;;
  *) usage ;;
esac
