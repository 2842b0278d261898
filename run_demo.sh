#!/usr/bin/env bash
# The main job: set up, then predict and simulate the paper's two Fig. 3
# actuators and print their rise and fall times and regime.
set -eo pipefail
cd "$(dirname "$0")"
source tools/setup.sh
for preset in fig3_viscous fig3_inertial; do
  echo "== predict --preset $preset"
  "$HASEL_ROS_BIN/predict" --preset "$preset"
  echo
  echo "== simulate --preset $preset --cycles 3 --summary"
  "$HASEL_ROS_BIN/simulate" --preset "$preset" --cycles 3 --output "log/$preset.csv" --summary
  echo "   (samples in log/$preset.csv)"
  echo
done
