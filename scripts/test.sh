#!/usr/bin/env bash
# The whole test suite: the formatters and linters (rustfmt, clippy, ruff), cargo tests of the Rust
# core, then pytest. Sets up .venv first if it is missing or stale (a fresh clone, as in CI), without
# running the demo.
set -euo pipefail
cd "$(dirname "$0")/.."
# --fast: the quick lane for working on the Python side (ruff, mypy, and pytest without the tests
# marked slow: under 3 minutes on two cores); no Rust lint or tests. CI (.ci/run) runs everything.
FAST=0
if [ "${1:-}" = "--fast" ]; then
  FAST=1
  shift
fi

if [ ! -x .venv/bin/python ] || [ ! -x .venv/bin/ruff ] \
  || ! .venv/bin/python -c "import dualexpo._native, torch, hypothesis, pytest, ray, OpenEXR, mypy" >/dev/null 2>&1; then
  bash scripts/setup.sh --no-demo
else
  # Rebuild the extension if the Rust sources changed (cargo makes this quick when nothing did).
  .venv/bin/python -m pip install -q --no-deps --no-build-isolation -e . 2>/dev/null \
    || .venv/bin/python -m pip install -q --no-deps -e .
fi

if [ "$FAST" = 1 ]; then
  echo "== fast lane: ruff, mypy, pytest -m 'not slow' =="
  .venv/bin/ruff format --check -q python tests benches experiments
  .venv/bin/ruff check -q python tests benches experiments
  .venv/bin/mypy
  exec .venv/bin/python -m pytest -q -m "not slow" "$@"
fi
echo "== lint: cargo fmt, clippy, ruff, mypy =="
cargo fmt --all --check
(cd fuzz && cargo fmt --check)
cargo clippy --workspace --all-targets --release -q -- -D warnings
.venv/bin/ruff format --check -q python tests benches experiments
.venv/bin/ruff check -q python tests benches experiments
.venv/bin/mypy  # the modules listed in pyproject.toml's [tool.mypy]
echo "lint: clean"
echo "== cargo test (dualexpo-core) =="
cargo test --release -q 2>&1
echo "== pytest =="
.venv/bin/python -m pytest -q "$@"
