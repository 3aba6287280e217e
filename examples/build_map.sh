#!/usr/bin/env bash
# Build the navigation map of the test area from the extract shipped in examples/, without network:
#   sgd fetch (cut the thesis's area out of the extract, P-10) | sgd augment (rules, overlay, addresses)
#
# Usage: examples/build_map.sh [OUTDIR]        (default: the current directory)
#   SGD_NOW=2026-04-01T12:00:00Z examples/build_map.sh out   judge closure windows at that time
# Writes OUTDIR/park.aug.osm (the augmented map), park.adr and park.addresses.json (the address
# list in both formats) and augment-summary.json (what augment mapped, parsed and defaulted).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
out="${1:-.}"
mkdir -p "$out"

now=()
if [[ -n "${SGD_NOW:-}" ]]; then
    now=(--now "$SGD_NOW")
fi

sgd fetch --source "$here/lohmuehlenpark.osm" \
  | sgd augment - -o "$out/park.aug.osm" --overlay "$here/overlay.yaml" \
        --addresses "$out/park.adr" "${now[@]}" --format json > "$out/augment-summary.json"
# The same address list as JSON, from the augmented map (augmenting it again changes nothing).
sgd -q augment "$out/park.aug.osm" -o "$out/park.aug2.osm" --overlay "$here/overlay.yaml" \
    --addresses "$out/park.addresses.json" "${now[@]}"
cmp -s "$out/park.aug.osm" "$out/park.aug2.osm" || { echo "build_map.sh: augment is not idempotent" >&2; exit 1; }
rm "$out/park.aug2.osm"
echo "build_map.sh: wrote $out/park.aug.osm, $out/park.adr, $out/park.addresses.json, $out/augment-summary.json" >&2
