"""The embedded default map (sgd/data) is what the pipeline builds from the shipped extract."""

from __future__ import annotations

import numpy as np

from sgd.data import data_path
from sgd.map.addresses import parse_adr
from sgd.map.graph import load_graph
from sgd.map.load import load_map


def test_shipped_graph_is_current(park_mesh) -> None:
    """If this fails, run examples/build_default_map.sh and commit sgd/data/lohmuehlenpark.*"""
    shipped = load_graph(data_path("lohmuehlenpark.npz"))
    fresh = park_mesh.graph
    assert shipped.name == "lohmuehlenpark"
    for name in (
        "node_id",
        "lat",
        "lon",
        "kind",
        "anchor",
        "indptr",
        "target",
        "highway",
        "surface",
        "width",
        "slope",
        "hazard",
        "barrier",
        "curb",
        "edge_kind",
        "way_name",
        "crossing",
    ):
        assert np.array_equal(getattr(shipped, name), getattr(fresh, name), equal_nan=True), name
    assert shipped.meta["addresses"] == fresh.meta["addresses"]
    adr = parse_adr(data_path("lohmuehlenpark.adr").read_text(encoding="utf-8"))
    assert {e.address for e in adr} == {e.address for e in park_mesh.addresses}


def test_load_map_default_has_addresses() -> None:
    loaded = load_map()
    assert loaded.addresses is not None and loaded.addresses.lookup("Berliner Tor 21").nodes
    assert loaded.graph.n_nodes == 5482  # issue 16: footway areas walked inside; issue 18: Steindamm's sidewalks
    # (tagged), and the assumed sidewalks of the untagged Steindamm and Lübeckertordamm stubs
