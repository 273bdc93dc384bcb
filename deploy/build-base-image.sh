#!/usr/bin/env bash
# Build a local stand-in for the public `python:3.11-slim` base image, from Debian packages
# only: a debootstrapped bookworm minbase rootfs with python3 (3.11), python3-venv and
# python3-pip, imported into Docker. It exists for machines that reach Debian's mirrors
# and PyPI but no image registry (CI here); elsewhere use the public image.
#
#   deploy/build-base-image.sh [--tag swarm-base:bookworm] [--mirror URL] [--force]
#
# Idempotent: it does nothing if the tag already exists (unless --force). Needs root for
# debootstrap (it uses sudo when not root) and installs debootstrap with apt-get if missing.
set -euo pipefail

TAG="swarm-base:bookworm"
SUITE="bookworm"
MIRROR="${DEBIAN_MIRROR:-http://deb.debian.org/debian}"
CACHE_DIR="${SWARM_DEBOOTSTRAP_CACHE:-/var/cache/swarm-debootstrap}"
FORCE=0
PACKAGES="python3,python3-venv,python3-pip,ca-certificates,openssl"

usage() {
    cat <<EOF
usage: $(basename "$0") [--tag NAME:TAG] [--mirror URL] [--force] [--help]

Builds the Docker image NAME:TAG (default $TAG) from a Debian $SUITE minbase rootfs
with $PACKAGES, for use as deploy/Dockerfile's BASE_IMAGE.

  --tag NAME:TAG  image tag to create (default $TAG)
  --mirror URL    Debian mirror (default \$DEBIAN_MIRROR or http://deb.debian.org/debian)
  --force         rebuild even if the image already exists
  --help          show this help

Downloaded .debs are kept in \$SWARM_DEBOOTSTRAP_CACHE (default $CACHE_DIR).
EOF
}

die_usage() {
    echo "$(basename "$0"): $1" >&2
    echo "try '$(basename "$0") --help'" >&2
    exit 2
}

while [ $# -gt 0 ]; do
    case "$1" in
        --tag)
            [ $# -ge 2 ] && [ -n "$2" ] || die_usage "--tag needs a value"
            TAG="$2"
            shift 2
            ;;
        --mirror)
            [ $# -ge 2 ] && [ -n "$2" ] || die_usage "--mirror needs a value"
            MIRROR="$2"
            shift 2
            ;;
        --force) FORCE=1; shift ;;
        -h | --help) usage; exit 0 ;;
        *) die_usage "unknown argument '$1'" ;;
    esac
done
case "$TAG" in
    *[!a-zA-Z0-9._:/-]* | :* | *:) die_usage "'$TAG' is not a valid image tag" ;;
esac
case "$MIRROR" in
    http://* | https://*) ;;
    *) die_usage "--mirror must be an http:// or https:// URL, not '$MIRROR'" ;;
esac

command -v docker >/dev/null || { echo "docker is not installed" >&2; exit 1; }
if [ "$FORCE" = 0 ] && docker image inspect "$TAG" >/dev/null 2>&1; then
    echo "image $TAG already exists; nothing to do (--force rebuilds it)"
    exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    command -v sudo >/dev/null || { echo "debootstrap needs root, and sudo is missing" >&2; exit 1; }
    SUDO="sudo"
fi
if ! command -v debootstrap >/dev/null && [ ! -x /usr/sbin/debootstrap ]; then
    command -v apt-get >/dev/null || { echo "debootstrap is missing and this host has no apt-get" >&2; exit 1; }
    echo "installing debootstrap with apt-get"
    $SUDO apt-get update -qq
    $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends debootstrap
fi
DEBOOTSTRAP="$(command -v debootstrap || echo /usr/sbin/debootstrap)"

WORK="$(mktemp -d "${TMPDIR:-/tmp}/swarm-base.XXXXXX")"
ROOT="$WORK/rootfs"
cleanup() {
    local rc=$?
    # debootstrap mounts /proc and /sys inside the rootfs, and a run (failed, or one whose
    # unmount has not finished) can leave them: rm --one-file-system would then fail the
    # build after the image was made. The rootfs is no mount point, so look by prefix.
    { findmnt -n -l -o TARGET 2>/dev/null || true; } | { grep -F "$ROOT/" || true; } | sort -r |
        while read -r m; do $SUDO umount -l "$m" || true; done
    $SUDO rm -rf --one-file-system "$WORK" || echo "warning: could not remove $WORK" >&2
    exit "$rc"
}
trap cleanup EXIT

start=$(date +%s)
$SUDO mkdir -p "$CACHE_DIR"
echo "debootstrap $SUITE (minbase + $PACKAGES) from $MIRROR"
$SUDO "$DEBOOTSTRAP" --variant=minbase --include="$PACKAGES" --components=main \
    --cache-dir="$CACHE_DIR" "$SUITE" "$ROOT" "$MIRROR" >"$WORK/debootstrap.log" 2>&1 || {
    tail -n 30 "$WORK/debootstrap.log" >&2
    echo "debootstrap failed (full log above was cut to 30 lines)" >&2
    exit 1
}
# What an image does not need: package lists, caches, docs, man pages, locales.
$SUDO sh -c "cd '$ROOT' && rm -rf var/lib/apt/lists/* var/cache/apt/*.bin var/cache/apt/archives/*.deb \
    usr/share/doc/* usr/share/man/* usr/share/info/* usr/share/locale/* var/log/*.log tmp/*"

echo "importing the rootfs as $TAG"
$SUDO tar --numeric-owner -C "$ROOT" -c . | docker import \
    --change 'ENV LANG=C.UTF-8' \
    --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'CMD ["python3"]' \
    --change "LABEL org.opencontainers.image.description=\"Debian $SUITE minbase with python3, from deploy/build-base-image.sh\"" \
    - "$TAG" >/dev/null
echo "built $TAG in $(( $(date +%s) - start )) s: $(docker run --rm "$TAG" python3 --version)"
