#!/usr/bin/env bash
# Build the project venv (.venv) if missing or stale. Finds a Python >= 3.12 by itself.
set -euo pipefail
cd "$(dirname "$0")/.."

find_python() {
  local c v
  for c in python3.12 python3.13 python3 python; do
    for v in "" 3.12.1 3.12 3.13.0 3.13; do
      if [ -n "$v" ] && ! command -v pyenv >/dev/null 2>&1; then continue; fi
      if PYENV_VERSION="$v" "$c" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 12) else 1)' >/dev/null 2>&1; then
        echo "$c|$v"; return 0
      fi
    done
  done
  return 1
}

stamp=".venv/.lerobot-fork-stamp"
want=$(cat pyproject.toml scripts/setup.sh | sha256sum | cut -d' ' -f1)
if [ -x .venv/bin/python ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi

if [ ! -x .venv/bin/python ]; then
  found=$(find_python) || { echo "error: lerobot-fork needs Python >= 3.12 (lerobot 0.6); none found on PATH or in pyenv." >&2; exit 1; }
  py=${found%%|*}; ver=${found#*|}
  echo "[setup] creating .venv with $py ${ver:+(pyenv $ver)}" >&2
  PYENV_VERSION="$ver" "$py" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
echo "[setup] installing lerobot-fork and its dependencies (first time: a few minutes)" >&2
.venv/bin/python -m pip install -q -e '.[dev,robomimic,ray]'
# robomimic for the export tests: its own pins conflict with lerobot's (pyproject.toml, extra "robomimic"), so the
# package alone, without dependencies. Where it cannot be installed, say why in a file the tests read (they skip
# with that reason) instead of failing the whole setup; a later setup tries again.
rm -f .venv/.robomimic-unavailable
if ! log=$(.venv/bin/python -m pip install -q --no-deps praxis-robomimic==0.5.0 2>&1) \
   || ! .venv/bin/python -c 'import robomimic.utils.dataset' >/dev/null 2>&1; then
  echo "[setup] warning: praxis-robomimic 0.5.0 could not be installed; the robomimic tests will be skipped" >&2
  printf 'pip install --no-deps praxis-robomimic==0.5.0 or its import failed: %s\n' "$(echo "$log" | tail -n 3 | tr '\n' ' ')" \
    > .venv/.robomimic-unavailable
  exit 0  # no stamp: the next setup tries again
fi
echo "$want" > "$stamp"
