#!/usr/bin/env bash
# Puts real volumes into data/volumes/, taken only from Debian packages (apt), never from
# anywhere else, so that what the tests and demos read is pinned by the distribution.
#
#   data/fetch-volumes.sh          VolPack's brainsmall.den: an MRI head, 128x128x84 uint8
#                                  (package libvolpack1-dev)
#   data/fetch-volumes.sh --itk    also ITK's KmeansTest_T1UCharRaw.nii.gz: a T1 MRI head,
#                                  128x128x62 (package insighttoolkit5-examples; not by default,
#                                  as it pulls in a larger package few runs need)
#
# Idempotent: a package is installed only when missing, and a file is written only when it is
# absent or differs, so a second run prints nothing and changes nothing.
set -euo pipefail

usage() {
    sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'
}

with_itk=0
for argument in "$@"; do
    case "$argument" in
        --itk) with_itk=1 ;;
        -h | --help) usage; exit 0 ;;
        *) echo "fetch-volumes.sh: unknown argument '$argument' (try --help)" >&2; exit 2 ;;
    esac
done

script_dir=$(cd "$(dirname "$0")" && pwd)
volumes="$script_dir/volumes"
mkdir -p "$volumes"

is_installed() {
    dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q 'install ok installed'
}

# Installs a Debian package unless it is already there; silent when it is.
ensure_package() {
    local package=$1
    is_installed "$package" && return 0
    local as_root=()
    if [ "$(id -u)" -ne 0 ]; then
        if ! command -v sudo >/dev/null 2>&1; then
            echo "fetch-volumes.sh: $package is not installed, and installing it needs root or sudo" >&2
            exit 1
        fi
        as_root=(sudo)
    fi
    echo "fetch-volumes.sh: installing Debian package $package" >&2
    # Fresh containers often have no package lists yet.
    if ! apt-cache show "$package" >/dev/null 2>&1; then
        "${as_root[@]}" apt-get update -qq
    fi
    DEBIAN_FRONTEND=noninteractive "${as_root[@]}" apt-get install -y -qq --no-install-recommends "$package" >/dev/null
}

# Copies $1 to $2, or decompresses $1.gz when only that exists (Debian compresses some example
# files); leaves $2 alone when it already holds the same bytes.
install_volume() {
    local source=$1 target=$2
    local staged="$target.partial.$$"
    trap 'rm -f "$staged"' EXIT
    if [ -f "$source" ]; then
        cp "$source" "$staged"
    elif [ -f "$source.gz" ]; then
        gzip -dc "$source.gz" >"$staged"
    else
        echo "fetch-volumes.sh: $source not found (is the package complete?)" >&2
        exit 1
    fi
    if [ -f "$target" ] && cmp -s "$staged" "$target"; then
        rm -f "$staged"
    else
        mv "$staged" "$target"
        echo "fetch-volumes.sh: wrote $target" >&2
    fi
    trap - EXIT
}

ensure_package libvolpack1-dev
install_volume /usr/share/doc/libvolpack1-dev/examples/brainsmall.den "$volumes/brainsmall.den"

if [ "$with_itk" -eq 1 ]; then
    ensure_package insighttoolkit5-examples
    # The path differs between ITK releases; the package's file list is authoritative.
    itk_file=$(dpkg -L insighttoolkit5-examples | grep '/KmeansTest_T1UCharRaw\.nii\.gz$' | head -n 1 || true)
    if [ -z "$itk_file" ]; then
        echo "fetch-volumes.sh: insighttoolkit5-examples has no KmeansTest_T1UCharRaw.nii.gz" >&2
        exit 1
    fi
    install_volume "$itk_file" "$volumes/KmeansTest_T1UCharRaw.nii.gz"
fi
