"""The map pipeline as shell invocations, the way examples/ composes it."""

from __future__ import annotations

import json
from pathlib import Path

THEMATIC = {"highway-value", "surface-value", "barrier-value", "unparsable-number", "contradictory-tags"}
MISSING = {"missing-surface", "missing-width", "missing-incline"}


def test_fetch_validate_augment_validate_mesh_route(shell, park_osm: Path, tmp_path: Path) -> None:
    script = f"""
    set -e
    sgd fetch --source {park_osm} | sgd validate - --fail-on error -o report.txt && sgd fetch --source {park_osm} -o area.osm
    sgd -q augment area.osm -o area.aug.osm --addresses area.adr
    sgd validate area.aug.osm --format json -o aug.json
    sgd -q mesh area.aug.osm -o area.nav --graph area.npz
    sgd route "Berliner Tor 21" --from 53.5537574,10.0240248 --map area.npz --format json > route.json
    """
    result = shell(script, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "report.txt").read_text().startswith("sgd validate: <stdin>")
    report = json.loads((tmp_path / "aug.json").read_text())
    checks = {f["check"] for f in report["findings"]}
    # issue 4: after augment, no thematic findings for the navigation attributes, none missing
    assert not checks & THEMATIC, checks & THEMATIC
    assert not checks & MISSING
    assert report["summary"]["error"] == 0
    route = json.loads((tmp_path / "route.json").read_text())
    assert route["to"]["label"] == "Berliner Tor 21" and route["length_m"] > 100


def test_bad_data_stops_the_pipeline(shell, tmp_path: Path) -> None:
    (tmp_path / "bad.osm").write_text(
        "<osm version='0.6'><node id='1' lat='53.55' lon='10.02'/>"
        "<way id='1'><nd ref='1'/><nd ref='2'/><tag k='highway' v='footway'/></way></osm>"
    )
    result = shell("sgd validate bad.osm --fail-on error -o r.txt && echo next", cwd=tmp_path)
    assert result.returncode == 3 and "next" not in result.stdout
