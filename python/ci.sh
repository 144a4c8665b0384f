#!/usr/bin/env bash
# The Python binding's CI: build the wheel with maturin into a virtual environment
# (python/.venv, created if absent), install it, and run pytest against the release
# command-line binary. Exits non-zero on any failure.
#
#   bash python/ci.sh            # from the repository root (or anywhere)
#
# Environment: PYTHON (default python3), CARGO_TARGET_DIR (default the root target/),
# PYTEST_ARGS (extra pytest arguments). The binding is a member of the root workspace: after
# `cargo test --release` the release build of the command line is already done and the
# wheel compiles only pyo3, numpy and the binding itself (the dependencies have the same
# features in every build, see Cargo.toml).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/.." && pwd)"
venv="$here/.venv"
py="${PYTHON:-python3}"
# One target directory (absolute: the steps below run from other folders) for the command
# line and the wheel, so that the wheel reuses the compiled library and dependencies.
target_dir="${CARGO_TARGET_DIR:-$root/target}"
case "$target_dir" in /*) ;; *) target_dir="$PWD/$target_dir" ;; esac
export CARGO_TARGET_DIR="$target_dir"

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
"$venv/bin/maturin" build --release --locked -m "$here/Cargo.toml" -i "$venv/bin/python" -o "$wheels"
"$venv/bin/python" -m pip install --quiet --force-reinstall --no-deps "$wheels"/polarad-*.whl
t2=$(date +%s)
echo "== wheel built and installed in $((t2 - t1)) s"

echo "== pytest"
cd "$here/tests"
# From tests/, so that `import polarad` is the installed wheel, not the source folder.
POLARAD_BIN="$target_dir/release/polarad" "$venv/bin/python" -m pytest -p no:cacheprovider \
    -q ${PYTEST_ARGS:-} .
t3=$(date +%s)
echo "== python: pytest $((t3 - t2)) s, total $((t3 - t0)) s"
