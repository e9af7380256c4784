#!/usr/bin/env bash
# Do two revisions give the same results? Builds REV (default: the pinned revision below, the last
# one before the experiments crate was split) in a git worktree of its own and the working tree as
# it is, runs the same jobs with both and compares what they write:
#   - the main job (`quadpinn run`, the embedded star.toml): metrics.csv, every trajectory CSV and
#     weights file byte for byte, metrics.json without its wall times and provenance (its rows
#     carry the L-BFGS stage's iterations, evaluations and stop);
#   - the robustness study (`quadpinn robust --seeds 2 --epochs 300`): every flight record, byte
#     for byte (a study's records hold no wall times), and the report's CSV;
#   - a small ablation grid (`cargo xtask ablate` on configs/ablation.toml at width 16, depths 6
#     and 4, one seed, 300 epochs, a 3-epoch sweep of 20 epochs): every run and sweep record
#     with its `timing` removed, every trajectory and weights file byte for byte;
#   - GRID=slow adds the grid's slowest cells at full size (sigmoid, 4 layers of 128, every
#     fractional optimizer, tuned, 10,000 epochs: about 25 min of work) for the speed-ups that
#     must not move a number;
#   - the help text of every command of `quadpinn` and `cargo xtask`.
# Usage: ci/same-results.sh [REV]     (outputs and builds under target/same-results/)
# Exit status 0 when everything is identical; otherwise the differing files are listed.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
rev=${1:-441fd4a}
work=$root/target/same-results
mkdir -p "$work"
short=$(git rev-parse --short=12 "$rev")

# The reference revision: a worktree with a target directory of its own (kept between runs).
src=$work/src-$short
if [[ ! -d $src ]]; then
    git worktree add --detach "$src" "$short" >/dev/null
fi
echo "same-results: building $short" >&2
(cd "$src" && CARGO_TARGET_DIR=$work/target-$short cargo build --release --locked -p quadpinn -p xtask 2>&1 | tail -1)
echo "same-results: building the working tree" >&2
cargo build --release --locked -p quadpinn -p xtask 2>&1 | tail -1

grid_toml() { # the small grid: configs/ablation.toml shrunk
    sed -e 's/^depths = .*/depths = [6, 4]/' -e 's/^width = .*/width = 16/' -e 's/^seeds = .*/seeds = 1/' \
        -e 's/^epochs = .*/epochs = 300/' -e 's/^sweep_epochs = .*/sweep_epochs = 20/' \
        -e 's/^sweep_lr = .*/sweep_lr = [1e-4, 1e-2]/' -e 's/^sweep_per_decade = .*/sweep_per_decade = 1/' \
        "$1/configs/ablation.toml"
}
slow_toml() { # the slow cells at full size
    sed -e 's/^activations = .*/activations = ["sigmoid"]/' -e 's/^depths = .*/depths = [4]/' \
        -e 's/^optimizers = .*/optimizers = ["rlfgd", "cfgd", "glfgd"]/' -e 's/^hyper = .*/hyper = ["tuned"]/' \
        -e 's/^seeds = .*/seeds = 1/' -e 's/^controllers = .*/controllers = ["pid-tuned"]/' \
        "$1/configs/ablation.toml"
}

jobs_of() { # jobs_of BIN_DIR SRC_DIR OUT_DIR
    local bin=$1 srcdir=$2 out=$3
    rm -rf "$out" && mkdir -p "$out/help"
    for cmd in "" run simulate fly tune robust identify optbench; do
        "$bin/quadpinn" $cmd --help >"$out/help/quadpinn-${cmd:-main}.txt"
    done
    for cmd in "" ablate report; do
        "$bin/xtask" $cmd --help >"$out/help/xtask-${cmd:-main}.txt" 2>&1 || true
    done
    (cd "$srcdir" && "$bin/quadpinn" run --out-dir "$out/run" >/dev/null 2>&1)
    mv "$out"/run/run-* "$out/run/main"
    (cd "$srcdir" && "$bin/quadpinn" robust --seeds 2 --epochs 300 --jobs 2 --out "$out/robust" >/dev/null 2>&1)
    grid_toml "$srcdir" >"$out/grid.toml"
    (cd "$srcdir" && "$bin/xtask" ablate --grid "$out/grid.toml" --jobs 2 --out "$out/grid" >/dev/null 2>&1)
    if [[ "${GRID:-}" == slow ]]; then
        slow_toml "$srcdir" >"$out/slow.toml"
        (cd "$srcdir" && "$bin/xtask" ablate --grid "$out/slow.toml" --jobs 2 --out "$out/slow" >/dev/null 2>&1)
    fi
}

echo "same-results: running $short" >&2
jobs_of "$work/target-$short/release" "$src" "$work/out-$short"
echo "same-results: running the working tree" >&2
jobs_of "$root/target/release" "$root" "$work/out-head"

python3 - "$work/out-$short" "$work/out-head" <<'EOF'
import json, pathlib, sys

# Keys that hold wall times or the run's provenance by design: compared without them.
VOLATILE_KEYS = {"timing", "wall_s", "git_revision", "started_unix_s"}

def strip(v):
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items() if k not in VOLATILE_KEYS}
    if isinstance(v, list):
        return [strip(x) for x in v]
    return v

def normal(p):
    text = p.read_bytes()
    if p.suffix == ".json":
        return json.dumps(strip(json.loads(text)), sort_keys=True).encode()
    return text

a, b = map(pathlib.Path, sys.argv[1:])
skip = {"summary.md", "config.toml"}  # wall times, paths and git revisions
files_of = lambda d: {p.relative_to(d) for p in d.rglob("*") if p.is_file() and p.name not in skip and not p.name.startswith("invocation-")}
files = files_of  # robust/invocation-*.json: the provenance of each invocation
fa, fb = files(a), files(b)
bad = [f"only in {a.name}: {f}" for f in sorted(fa - fb)] + [f"only in {b.name}: {f}" for f in sorted(fb - fa)]
same = 0
for f in sorted(fa & fb):
    if normal(a / f) == normal(b / f):
        same += 1
    else:
        bad.append(f"differs: {f}")
print(f"same-results: {same} files identical", file=sys.stderr)
for line in bad:
    print(f"same-results: {line}", file=sys.stderr)
sys.exit(1 if bad else 0)
EOF
