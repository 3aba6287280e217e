#!/usr/bin/env bash
# Rebuild the embedded default map that ships in sgd/data/ (used when `sgd route` gets no --map):
#   the real Lohmühlenpark extract → sgd augment (default rules, no overlay) → sgd mesh with the
#   thesis's validation parameters (interpolation 5 m, minimum lane width 1.5 m).
# tests/test_default_map.py checks that the shipped files equal a fresh build.
#
# Usage: examples/build_default_map.sh [OUTDIR]    (default: sgd/data of this checkout)
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
out="${1:-$here/../sgd/data}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

sgd -q augment "$here/lohmuehlenpark.osm" -o "$work/lohmuehlenpark.aug.osm"
sgd mesh "$work/lohmuehlenpark.aug.osm" --name lohmuehlenpark --interpolate 5 --min-width 1.5 \
    -o "$work/lohmuehlenpark.nav" --graph "$out/lohmuehlenpark.npz" --addresses "$out/lohmuehlenpark.adr"
