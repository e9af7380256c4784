#!/usr/bin/env bash
# The Python package's tests (python/, docs/python.md): on a fresh machine with python3 (and its
# venv module) and a Rust toolchain, from the repository root:
#   1. a virtual environment at ${QUADPINN_PYENV:-target/pyenv} with the pinned maturin, NumPy,
#      Gymnasium and pytest of python/requirements-test.txt (from PyPI);
#   2. the extension built in release by maturin (python/Cargo.lock, --locked) into
#      ${CARGO_TARGET_DIR:-target}, the Rust tests' target directory, so that it reuses their
#      release artifacts, and its abi3 wheel installed into the venv;
#   3. the CLI binary target/release/quadpinn (built by `cargo test --workspace --release`; built
#      here when missing) for the tests that compare Python with the CLI bit for bit;
#   4. pytest on python/tests.
# Each stage prints its time. ci/test calls this after the Rust tests.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
venv=${QUADPINN_PYENV:-$root/target/pyenv}
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$root/target}
[[ $CARGO_TARGET_DIR = /* ]] || CARGO_TARGET_DIR=$root/$CARGO_TARGET_DIR
python=${PYTHON:-python3}
start=$SECONDS
stage_start=$SECONDS
stage() {
    echo "ci/python-test.sh: $1 in $((SECONDS - stage_start)) s" >&2
    stage_start=$SECONDS
}

# A Debian python3 without its venv module (package python3-venv), or no python3 at all: install
# them from the distribution's packages, as ci/slurm-test.sh does for Slurm.
if ! "$python" -c 'import venv, ensurepip' 2>/dev/null; then
    if command -v apt-get >/dev/null; then
        echo "ci/python-test.sh: installing python3 and python3-venv from Debian's packages" >&2
        DEBIAN_FRONTEND=noninteractive apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3 python3-venv >/dev/null
        python=python3
    else
        echo "ci/python-test.sh: $python has no venv module and apt-get is missing: install python3 with venv" >&2
        exit 1
    fi
fi
if [[ ! -x $venv/bin/python ]]; then
    "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r python/requirements-test.txt
stage "venv $venv with python/requirements-test.txt"

wheels=$CARGO_TARGET_DIR/wheels
rm -f "$wheels"/quadpinn-*.whl
(cd python && "$venv/bin/maturin" build --release --locked --out "$wheels")
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps "$wheels"/quadpinn-*.whl
stage "the package built (maturin, release) and installed"

if [[ ! -x $CARGO_TARGET_DIR/release/quadpinn ]]; then
    cargo build --release --locked --bin quadpinn
fi
stage "the CLI binary for the comparisons"

# pytest (not `python -m pytest`, which puts the working directory first on sys.path) so that
# `import quadpinn` is the installed wheel; QUADPINN_REQUIRE_CLI=1: a missing CLI fails, not skips.
(cd python && QUADPINN_REQUIRE_CLI=1 "$venv/bin/pytest" -q -p no:cacheprovider tests)
stage "pytest python/tests"
echo "ci/python-test.sh: everything passed in $((SECONDS - start)) s" >&2
