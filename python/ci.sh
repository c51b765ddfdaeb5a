#!/usr/bin/env bash
# The Python package in CI: its lints, `pip install .` into a virtual environment under target/
# (maturin, numpy, pandas and pytest from python/requirements-ci.txt), and python/tests against
# the command line built from the same tree.
set -euo pipefail
cd "$(dirname "$0")/.."
# its own target directory: maturin builds PyO3 with other environment variables, and sharing
# one would rebuild PyO3 twice per run
CARGO_TARGET_DIR=target/python-lint cargo clippy --release -p mmnarx-python -- -D warnings
venv=target/python-venv
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
export PATH="$PWD/$venv/bin:$PATH"
pip="pip --quiet --disable-pip-version-check"
$pip install -r python/requirements-ci.txt
# the build backend (maturin) is the venv's, so no isolated build environment is downloaded
$pip install --no-build-isolation --no-deps --force-reinstall .
# the binary `cargo test --release` builds (nothing to do right after it)
cargo test --release --no-run --quiet
MMNARX_BIN="$PWD/target/release/mmnarx" python -m pytest -q python/tests
