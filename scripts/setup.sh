#!/bin/sh
# One-time set-up for `make demo` / `make test` on a Debian machine:
# system packages (via apt-get when root) and the Python venv in .venv.
set -eu
cd "$(dirname "$0")/.."

PKGS="libclang-dev liblcm-dev liblcm-bin libopenblas-dev libopenblas-pthread-dev libgfortran-12-dev libglib2.0-dev pkg-config python3-venv fonts-dejavu-core iproute2 util-linux g++ binutils"

missing=""
for p in $PKGS; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        echo "setup: installing system packages:$missing"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $missing
    elif command -v sudo >/dev/null && sudo -n true 2>/dev/null; then
        echo "setup: installing system packages with sudo:$missing"
        sudo apt-get update -qq
        sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $missing
    else
        echo "setup: missing system packages:$missing" >&2
        echo "setup: run as root, or: sudo apt-get install$missing" >&2
        exit 1
    fi
fi

if ! command -v cargo >/dev/null; then
    echo "setup: cargo not found; install a Rust toolchain (https://rustup.rs) first" >&2
    exit 1
fi

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    echo "setup: creating Python venv in .venv"
    "$PY" -m venv .venv
fi
if ! cmp -s scripts/requirements.txt .venv/.requirements 2>/dev/null; then
    echo "setup: installing Python packages"
    .venv/bin/python -m pip install -q --upgrade pip
    .venv/bin/python -m pip install -q -r scripts/requirements.txt
    cp scripts/requirements.txt .venv/.requirements
fi
echo "setup: ok"
