#!/usr/bin/env bash
# Creates (or reuses) the peer virtual environment target/bench-venv with the pinned SysIdentPy and nfoursid.
# Idempotent: an existing venv whose packages already match requirements.txt is left alone.
# Needs: python3 (3.11) with the venv module, and PyPI through pip. Prints the venv's python path.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
venv="$root/target/bench-venv"
req="$here/requirements.txt"
py="${PYTHON:-python3}"

if ! command -v "$py" >/dev/null 2>&1; then
    echo "setup.sh: error: $py not found (set PYTHON=/path/to/python3.11)" >&2
    exit 1
fi
if [[ ! -x "$venv/bin/python" ]]; then
    echo "setup.sh: creating $venv" >&2
    "$py" -m venv "$venv" || { echo "setup.sh: error: '$py -m venv' failed (Debian: apt-get install python3-venv)" >&2; exit 1; }
fi
stamp="$venv/.requirements.sha256"
want="$(sha256sum "$req" | cut -d' ' -f1)"
if [[ -f "$stamp" && "$(cat "$stamp")" == "$want" ]] && "$venv/bin/python" -c "import sysidentpy, nfoursid, numpy" 2>/dev/null; then
    echo "setup.sh: reusing $venv" >&2
else
    echo "setup.sh: installing $req into $venv" >&2
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$req" \
        || { echo "setup.sh: error: pip install failed (PyPI reachable?)" >&2; exit 1; }
    "$venv/bin/python" -c "import sysidentpy, nfoursid, numpy" \
        || { echo "setup.sh: error: sysidentpy does not import after install" >&2; exit 1; }
    echo "$want" > "$stamp"
fi
echo "$venv/bin/python"
