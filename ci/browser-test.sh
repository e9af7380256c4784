#!/usr/bin/env bash
# ci/browser-test.sh: the report pages in a real headless browser (#24).
#
#   1. installs Chromium from Debian's packages when it is missing (needs root and apt),
#   2. builds quadpinn as `cargo test --workspace --release` does (a no-op after ci/test's tests),
#   3. writes the pages a user opens: the main job's results/run-<id>/index.html (the embedded
#      default config: every controller in both conditions), `quadpinn identify --svg DIR`'s
#      DIR/index.html (the shipped NanoBench flights, one seed), the robustness study's
#      report/index.html and the grid report's index.html (the tiny study and grid of
#      ci/slurm/tool.py),
#   4. ci/browser-check.py --self-test on the run's page: the checker must refuse a copy with an
#      empty figure, one with a figure missing and one with a script error (and accept the page),
#   5. ci/browser-check.py on every page: each loads with no script or console error, every
#      figure renders with a non-zero size; a screenshot of each is kept in
#      ${QUADPINN_ARTIFACTS:-ci-artifacts}/screenshots (the CI's artifacts).
set -euo pipefail
REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$REPO"
start=$SECONDS
if ! command -v chromium >/dev/null 2>&1; then
    echo "ci/browser-test.sh: installing Chromium (apt)" >&2
    apt-get update -q >/dev/null
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends chromium >/dev/null
fi
cargo test --workspace --release --locked --no-run >/dev/null 2>&1 || {
    echo "ci/browser-test.sh: cargo build failed" >&2
    exit 1
}
bin=$REPO/target/release/quadpinn
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
"$bin" run --out-dir "$scratch/results" >"$scratch/run.log" 2>&1 || {
    cat "$scratch/run.log" >&2
    exit 1
}
"$bin" identify --nanobench data/nanobench --seeds 1 --svg "$scratch/identify" >"$scratch/identify.log" 2>&1 || {
    cat "$scratch/identify.log" >&2
    exit 1
}
python3 ci/slurm/tool.py tiny-study "$REPO" >"$scratch/study.toml"
"$bin" robust "$scratch/study.toml" --out "$scratch/robust-study" >"$scratch/robust.log" 2>&1 || {
    cat "$scratch/robust.log" >&2
    exit 1
}
python3 ci/slurm/tool.py tiny-grid "$REPO" >"$scratch/grid.toml"
{ "$REPO/target/release/xtask" ablate --grid "$scratch/grid.toml" --seeds 1 --epochs 3 --out "$scratch/grid" &&
    "$REPO/target/release/xtask" report "$scratch/grid" --out "$scratch/grid/report"; } >"$scratch/grid.log" 2>&1 || {
    cat "$scratch/grid.log" >&2
    exit 1
}
run_page=$(ls "$scratch"/results/run-*/index.html)
python3 ci/browser-check.py --self-test "$run_page"
python3 ci/browser-check.py --screenshots "${QUADPINN_ARTIFACTS:-$REPO/ci-artifacts}/screenshots" \
    "$run_page" "$scratch/identify/index.html" "$scratch/robust-study/report/index.html" \
    "$scratch/grid/report/index.html"
echo "ci/browser-test.sh: done in $((SECONDS - start)) s" >&2
