#!/usr/bin/env bash
# Create (or reuse) benchmarks/.venv-rotorpy: a venv of its own with RotorPy 3.0.0 for the speed anchor
# (benchmarks/rotorpy_anchor.py). Not the project's venv; nothing of the project is installed in it.
#
# Idempotent: if the venv exists and imports rotorpy 3.0.0 (the modules the anchor uses), it is reused and
# nothing is downloaded. Otherwise it is (re)created with `python3 -m venv` and filled from PyPI.
#
# What is installed: rotorpy==3.0.0 with its declared default dependencies, every package pinned below
# (the full resolved set, checked with `pip check`). rotorpy 3.0.0's default dependencies are light
# (numpy, scipy, matplotlib, pandas, pyyaml, cvxopt, tqdm, gymnasium, timed_count); torch is only in its
# extras ([batched], [learning], [all], ...), which are not installed, and gymnasium 1.x's core pulls no
# torch or CUDA. About 30 s and ~500 MB. The anchor itself only imports numpy, scipy, matplotlib and pandas.
#
# Usage: bash benchmarks/setup_rotorpy.sh            (prints the venv's python path on its last line)
#        PYTHON=/path/to/python3.11 bash benchmarks/setup_rotorpy.sh
#        FORCE=1 bash benchmarks/setup_rotorpy.sh     (rebuild even if the venv looks fine)
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="$here/.venv-rotorpy"
python="${PYTHON:-python3}"

# Pinned set (resolved for CPython 3.11, x86_64 manylinux wheels). The pins need Python >= 3.11
# (numpy 2.4, scipy 1.17, pandas 3.1).
pins=(
  rotorpy==3.0.0
  numpy==2.4.6
  scipy==1.17.1
  matplotlib==3.11.2
  pandas==3.1.2
  PyYAML==6.0.4
  cvxopt==1.3.3
  tqdm==4.70.1
  gymnasium==1.4.0
  timed-count==2.0.0
  stoppy==1.0.5
  cloudpickle==3.1.3
  Farama-Notifications==0.0.6
  typing_extensions==4.16.0
  contourpy==1.3.3
  cycler==0.12.1
  fonttools==4.69.1
  kiwisolver==1.5.1
  packaging==26.4
  pillow==13.0.0
  pyparsing==3.3.3
  python-dateutil==4.0.0
  tzdata==2026.6
)

check_venv() {
  # True when the venv's python imports rotorpy 3.0.0 and the modules the anchor needs.
  [ -x "$venv/bin/python" ] || return 1
  "$venv/bin/python" - <<'EOF' >/dev/null 2>&1
import os
os.environ.setdefault("MPLBACKEND", "Agg")
from importlib import metadata
assert metadata.version("rotorpy") == "3.0.0", metadata.version("rotorpy")
import rotorpy.environments, rotorpy.vehicles.multirotor, rotorpy.controllers.quadrotor_control  # noqa
import rotorpy.trajectories.circular_traj, rotorpy.vehicles.crazyflie_params, rotorpy.wind.default_winds  # noqa
EOF
}

if [ "${FORCE:-0}" != "1" ] && check_venv; then
  echo "setup_rotorpy: reusing $venv (rotorpy 3.0.0 importable)" >&2
  echo "$venv/bin/python"
  exit 0
fi

if ! "$python" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)'; then
  echo "setup_rotorpy: $python is $("$python" -V 2>&1); the pinned set needs Python >= 3.11 (set PYTHON=...)" >&2
  exit 2
fi

start=$(date +%s)
echo "setup_rotorpy: creating $venv with $("$python" -V 2>&1)" >&2
rm -rf "$venv"
"$python" -m venv "$venv"
# Keep the venv out of git without touching the project's .gitignore.
printf '*\n' > "$venv/.gitignore"
"$venv/bin/python" -m pip install --quiet --only-binary=:all: "${pins[@]}"
"$venv/bin/python" -m pip check >&2
if "$venv/bin/python" -c 'import importlib.util, sys; sys.exit(0 if importlib.util.find_spec("torch") else 1)'; then
  echo "setup_rotorpy: torch got installed, which this anchor must not pull in" >&2
  exit 1
fi
if ! check_venv; then
  echo "setup_rotorpy: rotorpy 3.0.0 does not import from $venv" >&2
  exit 1
fi
echo "setup_rotorpy: ready in $(( $(date +%s) - start )) s" >&2
echo "$venv/bin/python"
