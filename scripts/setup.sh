#!/usr/bin/env bash
# Install everything skin_fenicsx needs on a Debian 12 or 13 host, idempotently:
# the FEniCSx stack from Debian's packages (with OpenBLAS), a virtual environment
# that sees them, and an editable install of the package.
# Usage: scripts/setup.sh [VENV_DIR]   (default .venv)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${1:-$here/.venv}"
pkgs=(python3-dolfinx-real python3-gmsh python3-yaml python3-pytest python3-matplotlib
      python3-scipy python3-venv python3-pip python3-setuptools python3-flake8 libopenblas0-serial
      openmpi-bin)

missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "[setup] installing Debian packages: ${missing[*]}"
  sudo_cmd=""
  [ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $sudo_cmd apt-get update -qq
  $sudo_cmd apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

if [ ! -x "$venv/bin/python" ]; then
  echo "[setup] creating virtual environment $venv"
  /usr/bin/python3 -m venv --system-site-packages "$venv"
fi
if ! "$venv/bin/python" -c "import skin_fenicsx" 2>/dev/null \
   || [ "$here/pyproject.toml" -nt "$venv/.skin_fenicsx_installed" ]; then
  echo "[setup] installing skin_fenicsx (editable) into $venv"
  "$venv/bin/python" -m pip install -q --no-build-isolation --no-deps -e "$here"
  touch "$venv/.skin_fenicsx_installed"
fi
