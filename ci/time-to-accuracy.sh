#!/usr/bin/env bash
# Time to a star plan within 1 mm position MAE and 4.5 mrad roll/pitch MAE, one core, the same
# recipe on both sides: configs/star.toml's (3 x 64 tanh, N = 128, the spec's tuned options, Adam
# 1,500 epochs in f32 from 1e-3 decaying to 1e-4, then L-BFGS in f64 with memory 10) in the
# project (crates/flight/examples/time_to_accuracy.rs: More-Thuente line search) and in the JAX
# reference ../shared/refs/pinn_star_jax.py --lbfgs (optax's L-BFGS with its zoom line search),
# both checking the target every 50 steps with the clock stopped, interleaved seed by seed.
#
#   ci/time-to-accuracy.sh [SEEDS]     # default seeds 0 1 2 3 4 5; PASSES=3 passes over them
#   RECIPES=1 ci/time-to-accuracy.sh   # also the old comparison, recipe against recipe: the
#                                      # project's recipe against JAX on the spec's (6 x 128,
#                                      # N = 256, Adam 10,000 epochs), as docs/pinn.md first had it
#
# It prints one row per run and the medians per side with their ratio. Set-up of the reference: a
# virtual environment with JAX and optax (JAX_VENV, default /tmp/jaxref) is created if missing,
# as ../shared/refs/README.md describes; REFS points at the reference programs (default
# ../shared/refs beside the repository). Not part of ci/test: it measures speed, and a shared
# machine's speed drifts; run it on an otherwise idle machine.
set -euo pipefail
cd "$(dirname "$0")/.."
SEEDS=${*:-0 1 2 3 4 5}
PASSES=${PASSES:-3}
REFS=${REFS:-../shared/refs}
JAX_VENV=${JAX_VENV:-/tmp/jaxref}
OUT=${OUT:-target/time-to-accuracy}
mkdir -p "$OUT"
rm -f "$OUT/rust.jsonl" "$OUT/jax.jsonl"

cargo build --release --locked -p flight --example time_to_accuracy
ex=target/release/examples/time_to_accuracy
export RAYON_NUM_THREADS=1 XLA_FLAGS=--xla_cpu_multi_thread_eigen=false
if [ ! -d "$REFS" ]; then
  echo "$REFS not found: the JAX reference cannot run" >&2
  exit 1
fi
if [ ! -x "$JAX_VENV/bin/python" ]; then
  python3 -m venv "$JAX_VENV"
  "$JAX_VENV/bin/pip" install -q "jax==0.10.2" "jaxlib==0.10.2" optax numpy
fi
# The spec's tuned options, shared by both of the reference's recipes.
TUNED=(--fourier 8 --s_pos 2 --z_off 1.5 --s_ang 0.2 --s_u 0.1 --s_tau 0.02 --w_trk 100 --w_yaw 100
  --w_ic 100 --hard_ic exp --lr_end 0.1 --keep_best)

echo "| side | pass | seed | time to target | L-BFGS steps to it (evaluations here, iterations in JAX) | plan at the end |"
echo "| --- | --- | --- | --- | --- | --- |"
for pass in $(seq "$PASSES"); do
  for s in $SEEDS; do
    # 6,000 L-BFGS iterations on both sides (star.toml caps it at 4,000), so that a slow seed shows.
    taskset -c 0 "$ex" depth=3 width=64 points=128 adam=1500 lbfgs=6000 memory=10 check=50 seed="$s" \
      2>/dev/null | tail -n 1 | sed "s/^{/{\"pass\":$pass,/" | tee -a "$OUT/rust.jsonl" | python3 -c '
import json, sys
r = json.loads(sys.stdin.read())
hit = "%.3f s" % r["reached_s"] if r["reached_s"] is not None else "not reached"
at = r["reached_at"] or {}
k = at["k"] if at.get("stage") == "lbfgs" else ""
print("| quadpinn | %d | %d | %s | %s | %.3f mm, %.2f mrad |" % (r["pass"], r["seed"], hit, k, r["pos_mae_mm"], r["att_mae_mrad"]))'
    taskset -c 0 "$JAX_VENV/bin/python" "$REFS/pinn_star_jax.py" --core 0 --seed "$s" --depth 3 --width 64 \
      --n 128 --epochs 1500 --lbfgs 6000 --memory 10 --check 50 --no_stop "${TUNED[@]}" \
      --json "$OUT/jax-raw.jsonl" | grep '^{' | sed "s/^{/{\"pass\":$pass,\"seed\":$s,/" | tee -a "$OUT/jax.jsonl" | python3 -c '
import json, sys
r = json.loads(sys.stdin.read())
reached = r.get("reached")
hit = "%.3f s (+%.1f s compile)" % (reached["s"], r["compile_s"]) if reached else "not reached"
k = reached["k"] if reached and reached.get("stage") == "lbfgs" else ""
p = sum(r["pos_mae_cm"]) / 3 * 10
print("| JAX | %d | %d | %s | %s | %.3f mm, %.2f mrad |" % (r["pass"], r["seed"], hit, k, p, sum(r["ang_mae_mrad"][:2]) / 2))'
  done
done
python3 - "$OUT" <<'EOF'
import json, statistics, sys
out = sys.argv[1]
rust = [json.loads(l)["reached_s"] for l in open(f"{out}/rust.jsonl")]
jax = [(json.loads(l).get("reached") or {}).get("s") for l in open(f"{out}/jax.jsonl")]
def med(v):
    got = [x for x in v if x is not None]
    return statistics.median(got) if got else float("nan"), len(v) - len(got)
(mr, nr), (mj, nj) = med(rust), med(jax)
print(f"\nmedian time to target, same recipe: quadpinn {mr:.3f} s ({nr} not reached), "
      f"JAX {mj:.3f} s ({nj} not reached): JAX / quadpinn = {mj / mr:.2f}x")
EOF

if [ "${RECIPES:-0}" = 1 ]; then
  echo
  echo "Recipe against recipe (the first comparison of docs/pinn.md): JAX on the spec's recipe."
  for s in $SEEDS; do
    taskset -c 0 "$JAX_VENV/bin/python" "$REFS/pinn_star_jax.py" --core 0 --seed "$s" --epochs 10000 \
      "${TUNED[@]}" --json "$OUT/jax-spec.jsonl" | grep '^{' | python3 -c '
import json, sys
r = json.loads(sys.stdin.readline())
seed = int(sys.argv[1])
p = sum(r["pos_mae_cm"]) / 3 * 10
a = sum(r["ang_mae_mrad"][:2]) / 2
hit = "%.2f s (end)" % r["train_s"] if p <= 1.0 and a <= 4.5 else "not reached"
print("| JAX, the spec recipe: 6x128 N=256 Adam 10000 | seed %d | %s | %.2f s (+%.1f s compile) | %.3f mm | %.2f mrad |"
      % (seed, hit, r["train_s"], r["compile_s"], p, a))' "$s"
  done
fi
