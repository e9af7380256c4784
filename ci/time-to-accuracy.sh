#!/usr/bin/env bash
# Time to a star plan within 1 mm position MAE and 4.5 mrad roll/pitch MAE (#11), one core:
# the project's recipes (crates/flight/examples/time_to_accuracy.rs) beside the JAX
# reference ../shared/refs/pinn_star_jax.py with the spec's tuned options, in the same session.
#
#   ci/time-to-accuracy.sh [SEEDS]        # default seeds: 0 1 2 3 4; JAX_EPOCHS="10000 20000"
#
# Set-up of the reference: a virtual environment with JAX (JAX_VENV, default /tmp/jaxref) is
# created if missing, as ../shared/refs/README.md describes. REFS points at the reference
# programs (default ../shared/refs beside the repository). Not part of ci/test: it measures
# speed, and a shared machine's speed drifts; run it on an otherwise idle machine.
set -euo pipefail
cd "$(dirname "$0")/.."
SEEDS=${*:-0 1 2 3 4}
REFS=${REFS:-../shared/refs}
JAX_VENV=${JAX_VENV:-/tmp/jaxref}
OUT=${OUT:-target/time-to-accuracy}
mkdir -p "$OUT"

cargo build --release --locked -p flight --example time_to_accuracy
ex=target/release/examples/time_to_accuracy
export RAYON_NUM_THREADS=1

echo "| recipe | seed | time to target | total | position MAE | roll/pitch MAE |"
echo "| --- | --- | --- | --- | --- | --- |"
for s in $SEEDS; do
  # The recipe of configs/star.toml: 3 x 64, N = 128, Adam 1500 epochs, then L-BFGS (star.toml
  # caps it at 4000 iterations; 6000 here, so that a seed that needs more than the cap shows).
  taskset -c 0 "$ex" depth=3 width=64 points=128 adam=1500 lbfgs=6000 memory=10 check=50 seed="$s" \
    2>/dev/null | tee -a "$OUT/rust.txt" | sed -n 1p
done
for s in $SEEDS; do
  # The spec's tuned options before: 6 x 128, N = 256, Adam 10,000 epochs.
  taskset -c 0 "$ex" depth=6 width=128 points=256 adam=10000 check=250 seed="$s" \
    2>/dev/null | tee -a "$OUT/rust.txt" | sed -n 1p
done

if [ -d "$REFS" ]; then
  if [ ! -x "$JAX_VENV/bin/python" ]; then
    python3 -m venv "$JAX_VENV"
    "$JAX_VENV/bin/pip" install -q "jax==0.10.2" "jaxlib==0.10.2" numpy
  fi
  for epochs in ${JAX_EPOCHS:-10000 20000}; do
    for s in $SEEDS; do
      "$JAX_VENV/bin/python" "$REFS/pinn_star_jax.py" --core 0 --seed "$s" --epochs "$epochs" \
        --fourier 8 --s_pos 2 --z_off 1.5 --s_ang 0.2 --s_u 0.1 --s_tau 0.02 --w_trk 100 \
        --w_yaw 100 --w_ic 100 --hard_ic exp --lr_end 0.1 --keep_best --json "$OUT/jax.jsonl" \
        | sed -n 1p | python3 -c '
import json, sys
r = json.loads(sys.stdin.readline())
epochs, seed = int(sys.argv[1]), int(sys.argv[2])
p = sum(r["pos_mae_cm"]) / 3 * 10
a = sum(r["ang_mae_mrad"][:2]) / 2
hit = "%.2f s (end)" % r["train_s"] if p <= 1.0 and a <= 4.5 else "not reached"
print("| JAX reference 6x128 N=256 adam %d | seed %d | %s | %.2f s (+%.1f s compile) | %.3f mm | %.2f mrad |"
      % (epochs, seed, hit, r["train_s"], r["compile_s"], p, a))' "$epochs" "$s"
    done
  done
else
  echo "($REFS not found: the JAX reference was not run)"
fi
