#!/usr/bin/env bash
# The estimator's own error in motion (issue #25, docs/estimator.md "In motion"): se3-tuned flies
# configs/estimator/circle-near-noiseless.toml (a 1 m circle at 1 m/s, the EKF on near-noiseless
# sensors) at every controller rate, with a motion-capture fix at every tick, in hover, and with
# the default indoor sensors; the table is what `quadpinn fly` prints of the estimate against the
# truth (position and attitude RMS over the flight).
# Usage: ci/estimator-in-motion.sh [QUADPINN]   (default: the release build of the working tree)
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-}
if [[ -z $bin ]]; then
    cargo build --release --locked -q -p quadpinn
    bin=target/release/quadpinn
fi
base=configs/estimator/circle-near-noiseless.toml
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# variant NAME TICK_HZ MOCAP_HZ TRAJECTORY(circle|hover) SENSORS(near|indoor): a config in $tmp.
variant() {
    local f=$tmp/$1.toml
    awk -v tick="$2" -v mocap="$3" -v traj="$4" -v sensors="$5" '
        /^\[/ { section = $0 }
        traj == "hover" && section == "[trajectory]" {
            if (!done) { print "[trajectory]\nkind = \"hover\"\nposition_m = [0.0, 0.0, 1.0]\nduration_s = 10.0\n"; done = 1 }
            next
        }
        sensors == "indoor" && section ~ /^\[conditions.sensor_models/ { next }
        sensors == "indoor" && /^estimator = / { print; print "sensors = \"indoor\""; next }
        /^tick_hz = / { print "tick_hz = " tick; next }
        /^rate_hz = / { print "rate_hz = " mocap; next }
        { print }
    ' "$base" >"$f"
    echo "$f"
}

fly() { # prints "position RMS | attitude RMS" of the estimate
    "$bin" fly --controller configs/controllers/se3-tuned.toml --config "$1" --config-conditions 2>&1 |
        sed -n 's/^estimate .*position RMS \([^ ]*\) m .*attitude RMS \([^ ]*\) rad.*/\1 m | \2 rad/p'
}

echo "| case | tick | position RMS | attitude RMS |"
echo "| --- | --- | --- | --- |"
echo "| hover, 10 s, near-noiseless | 200 Hz | $(fly "$(variant hover 200 100 hover near)") |"
for hz in 100 200 400 1000; do
    echo "| circle, near-noiseless | $hz Hz | $(fly "$(variant circle-$hz "$hz" 100 circle near)") |"
done
echo "| circle, near-noiseless, a fix at every tick | 200 Hz | $(fly "$(variant circle-fix 200 200 circle near)") |"
for hz in 100 200 1000; do
    echo "| circle, default indoor sensors | $hz Hz | $(fly "$(variant indoor-$hz "$hz" 100 circle indoor)") |"
done
