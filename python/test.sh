#!/usr/bin/env bash
# The Python package's tests: a virtualenv with the tools of requirements-test.txt (from
# PyPI), the package built into it by maturin (sharing cargo's target folder and the dev
# profile, so after `cargo test --workspace` only the extension itself is compiled), the
# command-line binary for the digest comparison, then pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${ROBOLOOP_VENV:-target/python-venv}"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r python/requirements-test.txt
VIRTUAL_ENV="$(cd "$venv" && pwd)" "$venv/bin/maturin" develop --quiet -m python/Cargo.toml
cargo build --quiet --bin roboloop
"$venv/bin/python" -m pytest -q python/tests "$@"
