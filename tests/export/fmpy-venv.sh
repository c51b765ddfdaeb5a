#!/usr/bin/env bash
# FMPy (tests/export/requirements-fmpy.txt, from PyPI) in a virtual environment under target/,
# for the FMU tests of tests/export.rs; prints the environment's python. As python/ci.sh makes
# its own: created once, then only checked against the pinned list.
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=target/fmpy-venv
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/pip" --quiet --disable-pip-version-check install -r tests/export/requirements-fmpy.txt >&2
echo "$PWD/$venv/bin/python"
