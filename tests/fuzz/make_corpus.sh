#!/usr/bin/env bash
# Regenerates the seed corpus (corpus/<target>/) from data/ and from fuzz_make_seeds, which
# writes the binary seeds with the project's own writers. Run from anywhere after building
# build-fuzz; the result is checked in, so run it only when a format or data/ changes.
#
#   tests/fuzz/make_corpus.sh [BUILD_DIR]      (default build-fuzz)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
build="${1:-$root/build-fuzz}"
corpus="$root/tests/fuzz/corpus"

rm -rf "$corpus"
mkdir -p "$corpus"/{fuzz_scene,fuzz_transfer_function,fuzz_tuning}
"$build/tools/fuzz_make_seeds" "$corpus"

cp "$root"/data/scenes/*.json "$corpus/fuzz_scene/"
cp "$root"/data/transfer-functions/*.json "$corpus/fuzz_transfer_function/"
cp "$root"/data/tuning/*.json "$corpus/fuzz_tuning/"
# fuzz_scene also reads "scene, a line --set, one override a line" and override-only inputs.
{
  cat "$root/data/scenes/marschner-lobb.json"
  printf '\n--set\ncamera.eye=[0.5,3,4]\nstep=0.25\nshading.specular=0\nvolume=other.vti\nillumination=global\n'
} >"$corpus/fuzz_scene/marschner-lobb-with-overrides.txt"
printf 'image.width=32\nlights.0.intensity=2\nbackground=[1,1,1,1]\npackages=rays\ntile_size=16\n' \
  >"$corpus/fuzz_scene/overrides-only.txt"
du -sh "$corpus"
