#!/usr/bin/env bash
# Creates .venv at the repository root and installs the project into it (idempotent).
# A fresh machine needs only Python >= 3.10; CPU torch is installed first so that no
# multi-GB CUDA build is pulled in, then the pinned project with its test extras.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
stamp=.venv/.installed-$(sha1sum pyproject.toml | cut -c1-12)

# Offscreen rendering on the CPU needs OSMesa; install it when we can (root + apt).
if ! ldconfig -p 2>/dev/null | grep -q libOSMesa; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "[setup] installing libosmesa6 for offscreen rendering"
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libosmesa6) >/dev/null
  else
    echo "[setup] warning: libOSMesa not found; rendering needs it (Debian: apt-get install libosmesa6)" >&2
  fi
fi

if [ -f "$stamp" ]; then
  exit 0
fi
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q torch==2.13.0
.venv/bin/python -m pip install -q -e ".[test]"
rm -f .venv/.installed-*
touch "$stamp"
echo "[setup] .venv ready"
