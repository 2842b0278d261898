#!/usr/bin/env bash
# The main job: set up, then run plant, command and observer on each of the
# paper's two Fig. 3 actuators (simulated, on simulated time at 5x real time,
# three square-wave cycles with polarity reversal) and print the observer's
# rise and fall times and regime beside the model's prediction.
set -eo pipefail
cd "$(dirname "$0")"
tools/setup.sh
source tools/env.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
for preset in fig3_viscous fig3_inertial; do
  echo "== $preset: bringup --simulated-time --time-scale 5 --cycles 3 --summary"
  "$HASEL_ROS_BIN/bringup" --preset "$preset" --simulated-time --time-scale 5 \
    --cycles 3 --summary 2>"log/$preset-bringup.log"
  echo "   (node logs in log/$preset-bringup.log)"
  echo
done
