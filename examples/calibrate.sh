#!/usr/bin/env bash
# Calibrate the simulated robot from logs, as one would the real one (README: sgd calibrate-odom):
#   three drives through the park and one recording standing still (sgd log record --sim)
#   → sgd calibrate-odom (wheel factors, track width) → sgd fit-covariance (GPS, IMU, odometry)
#   → robot.yaml and robot_localization's parameters.
#
# Usage: examples/calibrate.sh [OUTDIR]        (default: ./calibration-out)
# The true robot of examples/calibration/drive*.yaml: right factor 57.93/1.03 = 56.243,
# left 59.00/0.98 = 60.204, track width 0.71·1.05 = 0.7455 m.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
out="${1:-calibration-out}"
mkdir -p "$out"

for i in 0 1 2; do
    sgd log record --sim --scenario "$here/calibration/drive$i.yaml" --duration 75 --speed max --force -o "$out/drive$i.mcap"
done
sgd log record --sim --scenario "$here/calibration/still.yaml" --duration 90 --speed max --force -o "$out/still.mcap"

# The thesis's end-point method (start pose and end point of each drive, here from the truth) …
sgd calibrate-odom "$out"/drive?.mcap --truth-stream /sim/truth --method endpoints > "$out/endpoints.txt"
# … and the track method against the RTK receiver, writing the odometry section.
sgd calibrate-odom "$out"/drive?.mcap --truth-stream /gps/fix --fit wheel-factors,track-width \
    -o "$out/robot.yaml" --plot "$out/calibrate-odom.png" > "$out/track.txt"
# The covariances: IMU and GPS standing still, the (calibrated) odometry against the truth.
sgd fit-covariance "$out/still.mcap" "$out"/drive?.mcap --gps-cep 2.5 --cep-convention 2d \
    -o "$out/robot.yaml" --ros "$out/ekf.yaml" --plot "$out/fit-covariance.png" > "$out/covariance.txt"
cat "$out/endpoints.txt" "$out/track.txt" "$out/covariance.txt"
