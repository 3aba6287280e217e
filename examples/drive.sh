#!/usr/bin/env bash
# Drive the simulated robot through Lohmühlenpark and look at what it did (README: sgd drive):
#   sgd drive --sim --fast (the in-process simulator, the robot's drive code) with a log
#   → sgd drive --localize-only over that log (the filter alone, as for tuning)
#   → sgd log info / sgd log plot.
#
# Usage: examples/drive.sh [OUTDIR] [DEST]   (default: ./drive-out, "Stiftstraße 69")
# The robot starts at the thesis's start, the exit of U Berliner Tor, with the u-blox 6 model.
set -euo pipefail

out="${1:-drive-out}"
dest="${2:-Stiftstraße 69}"
mkdir -p "$out"

# Exit code 3 means "stopped safely before the destination": report it, still look at the log.
status=0
sgd drive --sim --fast --to "$dest" --from 53.5537574,10.0240248 --gnss ublox6 --seed 1 \
    --log "$out/drive.mcap" --force --format json > "$out/summary.json" || status=$?
if [ "$status" -ne 0 ] && [ "$status" -ne 3 ]; then exit "$status"; fi

sgd drive --localize-only "$out/drive.mcap" -o "$out/track.geojson"
sgd log info "$out/drive.mcap" > "$out/info.txt"
sgd log plot "$out/drive.mcap" -o "$out/drive.png"
cat "$out/summary.json"
exit "$status"
