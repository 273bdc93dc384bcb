#!/usr/bin/env bash
# Download the pinned wheels of deploy/requirements.txt into deploy/wheels/, for the image's
# Python (CPython 3.11 on glibc 2.36, Debian bookworm) and this machine's architecture.
# deploy/Dockerfile then installs from them with no index: the build needs no network, and
# works where containers cannot reach PyPI (offline CI, a TLS-intercepting proxy whose CA
# only the host trusts). Without wheels there, the build uses PyPI instead.
#
#   deploy/fetch-wheels.sh [--python PYTHON] [--clean]
set -euo pipefail

HERE="$(cd "$(dirname "$0")" && pwd)"
DEST="$HERE/wheels"
PYTHON="${PYTHON:-python3}"
CLEAN=0

usage() {
    cat <<EOF
usage: $(basename "$0") [--python PYTHON] [--clean] [--help]

Fills $DEST with the wheels pinned in deploy/requirements.txt (cp311, manylinux, $(uname -m)).

  --python PYTHON  interpreter whose pip downloads (default \$PYTHON or python3)
  --clean          remove wheels that are not pinned any more
  --help           show this help
EOF
}

while [ $# -gt 0 ]; do
    case "$1" in
        --python)
            [ $# -ge 2 ] && [ -n "$2" ] || { echo "$(basename "$0"): --python needs a value" >&2; exit 2; }
            PYTHON="$2"
            shift 2
            ;;
        --clean) CLEAN=1; shift ;;
        -h | --help) usage; exit 0 ;;
        *) echo "$(basename "$0"): unknown argument '$1' (try --help)" >&2; exit 2 ;;
    esac
done

arch="$(uname -m)"
# pip matches --platform tags exactly: list every manylinux level bookworm's glibc 2.36 runs.
platforms=(--platform "manylinux2014_$arch")
for minor in $(seq 17 36); do
    platforms+=(--platform "manylinux_2_${minor}_$arch")
done

if [ "$CLEAN" = 1 ]; then
    find "$DEST" -maxdepth 1 -name '*.whl' -delete
fi
mkdir -p "$DEST"
# Nothing to do when every pin already has its wheel (pip would still ask the index for each).
missing=0
while read -r pin; do
    name="${pin%%==*}" version="${pin#*==}"
    stem="$(echo "$name" | tr 'A-Z.-' 'a-z__')-$version-"
    compgen -G "$DEST/$stem*.whl" >/dev/null || compgen -G "$DEST/$name-$version-*.whl" >/dev/null \
        || missing=$((missing + 1))
done < <(grep -E '^[A-Za-z0-9._-]+==' "$HERE/requirements.txt" | sed 's/[[:space:]].*//')
if [ "$missing" = 0 ]; then
    echo "every pinned wheel is already in $DEST"
    exit 0
fi
start=$(date +%s)
"$PYTHON" -m pip download --quiet --disable-pip-version-check --no-deps \
    --only-binary=:all: --implementation cp --python-version 3.11 "${platforms[@]}" \
    -r "$HERE/requirements.txt" -d "$DEST"
echo "$(find "$DEST" -maxdepth 1 -name '*.whl' | wc -l) wheels in $DEST ($(du -sh "$DEST" | cut -f1), $(( $(date +%s) - start )) s)"
