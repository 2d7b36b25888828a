#!/usr/bin/env bash
# Idempotent set-up: Debian packages (envs/apt.txt), the virtual environment at .venv/
# with the pinned dependencies (envs/requirements.txt, locked by envs/constraints.txt),
# and grip itself in editable mode. A second run does nothing (stamp in .venv/).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

missing=()
while read -r pkg; do
  [[ -z "$pkg" || "$pkg" == \#* ]] && continue
  dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
done < envs/apt.txt
if ((${#missing[@]})); then
  echo "[setup] apt-get install ${missing[*]}"
  SUDO=""; [[ $(id -u) -ne 0 ]] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

PYTHON=${PYTHON:-python3}
if [[ ! -x .venv/bin/python ]]; then
  echo "[setup] creating .venv with $($PYTHON --version)"
  "$PYTHON" -m venv .venv
fi
stamp=".venv/.grip-deps-$(cat envs/requirements.txt envs/constraints.txt pyproject.toml | sha256sum | cut -c1-16)"
if [[ ! -f "$stamp" ]]; then
  echo "[setup] installing pinned dependencies into .venv (about a minute)"
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -r envs/requirements.txt -c envs/constraints.txt
  .venv/bin/python -m pip install -q --no-deps --no-build-isolation -e .
  # Build Anny's model cache and warp's kernels once, here, into the machine's cache (~/.cache/grip):
  # about 50 s on a new machine, a few seconds on one that has it. Otherwise the first workflow run's
  # parallel jobs would each build it at the same time.
  echo "[setup] building the body model's cache (about a minute on a new machine)"
  .venv/bin/grip body-info > /dev/null
  rm -f .venv/.grip-deps-*
  touch "$stamp"
fi
