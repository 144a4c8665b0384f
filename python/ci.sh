#!/usr/bin/env bash
# The Python binding's CI: build the wheel with maturin into a virtual environment
# (python/.venv, created if absent), install it, and run pytest against the release
# command-line binary. Exits non-zero on any failure.
#
#   bash python/ci.sh            # from the repository root (or anywhere)
#
# Environment: PYTHON (default python3), CARGO_TARGET_DIR for the binding (default
# the root target/, which shares the library and its dependencies with the cargo tests),
# PYTEST_ARGS (extra pytest arguments).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/.." && pwd)"
venv="$here/.venv"
py="${PYTHON:-python3}"

t0=$(date +%s)
if [ ! -x "$venv/bin/python" ]; then
    echo "== creating $venv"
    "$py" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --upgrade "maturin>=1.5,<2" numpy pytest

echo "== cargo build --release (the command line the tests compare with)"
(cd "$root" && cargo build --release --locked --bin polarad)

echo "== maturin build --release"
t1=$(date +%s)
wheels="$here/target/wheels"
rm -f "$wheels"/polarad-*.whl
CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}" \
    "$venv/bin/maturin" build --release --locked -m "$here/Cargo.toml" -i "$venv/bin/python" -o "$wheels"
"$venv/bin/python" -m pip install --quiet --force-reinstall --no-deps "$wheels"/polarad-*.whl
t2=$(date +%s)
echo "== wheel built and installed in $((t2 - t1)) s"

echo "== pytest"
cd "$here/tests"
# From tests/, so that `import polarad` is the installed wheel, not the source folder.
POLARAD_BIN="$root/target/release/polarad" "$venv/bin/python" -m pytest -p no:cacheprovider \
    -q ${PYTEST_ARGS:-} .
t3=$(date +%s)
echo "== python: pytest $((t3 - t2)) s, total $((t3 - t0)) s"
