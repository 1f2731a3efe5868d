#!/usr/bin/env bash
# The main job end to end on the shipped data: train on data/two_frame/train, evaluate on the
# held-out configurations in data/two_frame/test, write one rollout (CSV + Foxglove MCAP) and a
# picture. Everything lands in out/ (or $1).
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-out}"
mkdir -p "$out"

cargo build --release --quiet -p tpgp-cli
tpgp=target/release/tpgp

echo "== train"
"$tpgp" train data/two_frame/train -o "$out/two_frame.model.json" --seed 0

echo "== eval on held-out configurations"
"$tpgp" eval "$out/two_frame.model.json" data/two_frame/test | tee "$out/eval.txt"
"$tpgp" eval "$out/two_frame.model.json" data/two_frame/test --json > "$out/eval.json"

echo "== one rollout on a held-out configuration"
test_demo=data/two_frame/test/demo_000.mcap
"$tpgp" rollout "$out/two_frame.model.json" --frames-from "$test_demo" -o "$out/rollout.csv"
"$tpgp" rollout "$out/two_frame.model.json" --frames-from "$test_demo" -o "$out/rollout.mcap"

if "$tpgp" plot --help >/dev/null 2>&1; then
  echo "== picture"
  "$tpgp" plot "$out/two_frame.model.json" --demos data/two_frame/test/demo_000.mcap \
    data/two_frame/test/demo_001.mcap data/two_frame/test/demo_002.mcap \
    --rollout-on data/two_frame/test/demo_000.mcap data/two_frame/test/demo_001.mcap \
    data/two_frame/test/demo_002.mcap -o "$out/rollouts.png"
fi
echo "done: see $out/"
