#!/usr/bin/env bash
# Makes the tetrahedral grids of PBVR's benchmarks and scenes in data/generated-meshes/
# (gitignored), from Debian packages only:
#
#   head-300k.vtu, head-1250k.vtu   VolPack's MRI head (data/fetch-volumes.sh) as voxel cubes of 6
#                                   tetrahedra, every 2nd sample / every sample, the cubes of the
#                                   brightest corners kept: about 300k and 1.25M cells, the two
#                                   "dragon" grids of thesis tables 6.3 and 6.4 (`tierflow
#                                   tetrahedralize`, so the tierflow binary must be built)
#   ablation.vtk                    data/meshes/ablation.geo meshed by gmsh (package gmsh), about
#                                   1.2M cells around a needle tip spanning > 1000:1 in volume, with
#                                   a synthetic heat scalar (data/pbvr_mesh_convert.py); table 6.5
#   aneurysm.vtk                    the cerebral aneurysm of dolfin-doc's bcs demo (37,548 cells), a
#                                   distance-to-centroid scalar added
#   fire_ug.vtu                     mayavi2's room-fire CFD grid (temperature "t"), as shipped
#
#   data/make-pbvr-meshes.sh [--head] [--ablation] [--real] [--tierflow PATH] [--force]
#
# With no selection all are made. The two real meshes come from `apt-get download` + `dpkg -x`
# into a scratch folder (their packages' dependency trees are not installed). Idempotent: a file
# that exists is left alone (--force remakes it), and every file is written under a temporary
# name and renamed, so an interrupted run leaves no partial mesh.
set -euo pipefail

usage() { sed -n '2,24p' "$0" | sed 's/^# \{0,1\}//'; }

script_dir=$(cd "$(dirname "$0")" && pwd)
root=$(dirname "$script_dir")
out="$script_dir/generated-meshes"
tierflow="$root/build/tools/tierflow"
want_head=0 want_ablation=0 want_real=0 force=0
while [ $# -gt 0 ]; do
    case "$1" in
        --head) want_head=1 ;;
        --ablation) want_ablation=1 ;;
        --real) want_real=1 ;;
        --force) force=1 ;;
        --tierflow) shift; tierflow=${1:?--tierflow needs a path} ;;
        -h | --help) usage; exit 0 ;;
        *) echo "make-pbvr-meshes.sh: unknown argument '$1' (try --help)" >&2; exit 2 ;;
    esac
    shift
done
if [ $((want_head + want_ablation + want_real)) -eq 0 ]; then want_head=1 want_ablation=1 want_real=1; fi
mkdir -p "$out"

as_root=()
if [ "$(id -u)" -ne 0 ]; then as_root=(sudo); fi
ensure_package() {
    dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q 'install ok installed' && return 0
    echo "make-pbvr-meshes.sh: installing Debian package $1" >&2
    apt-cache show "$1" >/dev/null 2>&1 || "${as_root[@]}" apt-get update -qq
    DEBIAN_FRONTEND=noninteractive "${as_root[@]}" apt-get install -y -qq --no-install-recommends "$1" >/dev/null
}
needs() { [ "$force" -eq 1 ] || [ ! -s "$out/$1" ]; }

scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT

if [ "$want_head" -eq 1 ] && { needs head-300k.vtu || needs head-1250k.vtu; }; then
    if [ ! -x "$tierflow" ]; then
        echo "make-pbvr-meshes.sh: $tierflow not found: build first (tools/setup.sh) or pass --tierflow" >&2
        exit 1
    fi
    "$script_dir/fetch-volumes.sh"
    head="$script_dir/volumes/brainsmall.den"
    # `tierflow tetrahedralize` writes beside the target and renames.
    if needs head-300k.vtu; then "$tierflow" tetrahedralize "$head" -o "$out/head-300k.vtu" --stride 2 --max-cells 300000; fi
    if needs head-1250k.vtu; then "$tierflow" tetrahedralize "$head" -o "$out/head-1250k.vtu" --stride 1 --max-cells 1250000; fi
fi

if [ "$want_ablation" -eq 1 ] && needs ablation.vtk; then
    ensure_package gmsh
    # -setnumber before the file: gmsh reads the .geo as soon as it meets it.
    gmsh -setnumber scale 0.235 "$script_dir/meshes/ablation.geo" -3 -format vtk -o "$scratch/ablation-gmsh.vtk" \
        -nt "$(nproc)" >"$scratch/gmsh.log" 2>&1 || { tail -5 "$scratch/gmsh.log" >&2; exit 1; }
    python3 "$script_dir/pbvr_mesh_convert.py" gmsh-ablation "$scratch/ablation-gmsh.vtk" "$out/ablation.vtk"
fi

if [ "$want_real" -eq 1 ] && { needs aneurysm.vtk || needs fire_ug.vtu; }; then
    (cd "$scratch" && apt-get download dolfin-doc mayavi2 >/dev/null 2>&1) || {
        "${as_root[@]}" apt-get update -qq
        (cd "$scratch" && apt-get download dolfin-doc mayavi2 >/dev/null)
    }
    for deb in "$scratch"/*.deb; do dpkg -x "$deb" "$scratch/root"; done
    if needs aneurysm.vtk; then
        python3 "$script_dir/pbvr_mesh_convert.py" dolfin \
            "$scratch/root/usr/share/dolfin/demo/documented/bcs/aneurysm.xml.gz" "$out/aneurysm.vtk"
    fi
    if needs fire_ug.vtu; then
        cp "$scratch/root/usr/share/doc/mayavi2/examples/mayavi/data/fire_ug.vtu" "$out/fire_ug.vtu.partial"
        mv "$out/fire_ug.vtu.partial" "$out/fire_ug.vtu"
        echo "make-pbvr-meshes.sh: wrote $out/fire_ug.vtu" >&2
    fi
fi
