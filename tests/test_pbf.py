"""The osmium-filtered PBF clip (sgd.osm.pbf) gives what the element-by-element reader gives.

Both paths run on real data: Monaco (tests/data/osm, written to PBF by osmium itself) and the
Lohmühlenpark extract, each cut by boxes inside, across the border and outside, by a polygon,
and with a non-default selection.
"""

from __future__ import annotations

import functools
from pathlib import Path

import osmium
import pytest

from sgd.errors import InputError
from sgd.geo import BBox, PolygonArea
from sgd.inputlimits import InputTooLargeError
from sgd.osm.extract import Clipper, Selection
from sgd.osm.fetch import extract_file
from sgd.osm.io import OsmReader, is_pbf_file, read_osm
from sgd.osm.pbf import iter_pbf, output_pbf, scan_pbf

DATA = Path(__file__).parent / "data" / "osm"
MONACO_BOXES = [
    BBox(43.725, 7.41, 43.745, 7.435),  # the middle
    BBox(43.70, 7.40, 43.735, 7.45),  # across the border of the extract
]


def _osmium_pbf(source: Path, target: Path) -> Path:
    """The source converted to PBF by osmium (its own reader and writer)."""
    writer = osmium.SimpleWriter(str(target))
    try:
        for obj in osmium.FileProcessor(str(source)):
            writer.add(obj)
    finally:
        writer.close()
    return target


@pytest.fixture(scope="module")
def monaco_pbf(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _osmium_pbf(DATA / "monaco.osm.gz", tmp_path_factory.mktemp("pbf") / "monaco.osm.pbf")


@pytest.fixture(scope="module")
def park_pbf(park_osm: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _osmium_pbf(park_osm, tmp_path_factory.mktemp("pbf") / "park.osm.pbf")


@functools.cache
def _generic(path: Path, area: object, selection: Selection) -> tuple[list, dict]:
    """The element-by-element clip (the reference; slow, so once per case)."""
    generic = Clipper(area, selection)  # type: ignore[arg-type]
    generic.scan(OsmReader(path))
    return list(generic.output(OsmReader(path))), generic.stats.as_dict()


def _both(path: Path, area: object, selection: Selection) -> tuple[tuple[list, dict], tuple[list, dict]]:
    slow, slow_stats = _generic(path, area, selection)
    fast_clipper = Clipper(area, selection)  # type: ignore[arg-type]
    scan_pbf(fast_clipper, str(path), name=path.name)
    fast = list(output_pbf(fast_clipper, str(path), name=path.name))
    return (slow, slow_stats), (fast, fast_clipper.stats.as_dict())


@pytest.mark.parametrize("box", MONACO_BOXES, ids=["middle", "border"])
def test_monaco_clip_is_the_same(monaco_pbf: Path, box: BBox) -> None:
    (slow, slow_stats), (fast, fast_stats) = _both(monaco_pbf, box, Selection())
    assert fast == slow
    assert fast_stats == slow_stats


def test_monaco_polygon_and_other_selection(monaco_pbf: Path) -> None:
    import shapely.geometry

    triangle = PolygonArea(shapely.geometry.Polygon([(7.41, 43.725), (7.435, 43.725), (7.42, 43.745)]))
    selection = Selection(exclude_highway=())
    (slow, slow_stats), (fast, fast_stats) = _both(monaco_pbf, triangle, selection)
    assert len(slow) > 1000
    assert fast == slow
    assert fast_stats == slow_stats


def test_park_clip_is_the_same(park_pbf: Path) -> None:
    """The park holds nodes with negative ids (JOSM's): osmium's index cannot, so Python reads it all."""
    box = BBox(53.5545, 10.0205, 53.5565, 10.0230)
    (slow, slow_stats), (fast, fast_stats) = _both(park_pbf, box, Selection())
    assert fast_stats["nodes_kept"] > 100
    assert fast == slow
    assert fast_stats == slow_stats


def test_reading_pbf_gives_every_element(monaco_pbf: Path) -> None:
    data = read_osm(monaco_pbf)
    assert data.counts() == {"nodes": 13739, "ways": 1944, "relations": 77}
    assert is_pbf_file(monaco_pbf)
    first = next(iter_pbf(str(monaco_pbf), name="monaco"))
    assert first == next(iter(data.nodes.values()))
    assert set(first.meta) <= {"version", "timestamp", "changeset", "uid", "user"}


def test_extract_file_takes_the_fast_path_and_writes_the_same(monaco_pbf: Path, tmp_path: Path) -> None:
    box = MONACO_BOXES[0]
    result = extract_file(monaco_pbf, box, tmp_path / "fast.osm")
    expected, stats = _generic(monaco_pbf, box, Selection())
    written = read_osm(tmp_path / "fast.osm")
    assert list(written.elements()) == expected
    assert result.stats.as_dict() == stats


def test_unsorted_pbf_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "unsorted.osm.pbf"
    writer = osmium.SimpleWriter(str(path))
    writer.add_way(osmium.osm.mutable.Way(id=1, nodes=[1, 2], tags={"highway": "footway"}))
    writer.add_node(osmium.osm.mutable.Node(id=1, location=(10.0, 53.0)))
    writer.add_node(osmium.osm.mutable.Node(id=2, location=(10.001, 53.0)))
    writer.close()
    with pytest.raises(InputError, match="comes after way 1"):
        scan_pbf(Clipper(BBox(52.9, 9.9, 53.1, 10.1), Selection()), str(path), name="unsorted")


def test_input_limits_hold(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    path = tmp_path / "tags.osm.pbf"
    writer = osmium.SimpleWriter(str(path))
    writer.add_node(osmium.osm.mutable.Node(id=1, location=(10.0, 53.0), tags={f"k{i}": "v" for i in range(9)}))
    writer.add_node(osmium.osm.mutable.Node(id=2, location=(10.001, 53.0)))
    writer.add_way(osmium.osm.mutable.Way(id=1, nodes=[1, 2], tags={"highway": "footway"}))
    writer.close()
    monkeypatch.setenv("SGD_MAX_TAGS_PER_ELEMENT", "8")
    with pytest.raises(InputTooLargeError, match="max_tags_per_element"):
        read_osm(path)
    with pytest.raises(InputTooLargeError, match="max_tags_per_element"):
        extract_file(path, BBox(52.9, 9.9, 53.1, 10.1), tmp_path / "out.osm")
    assert not (tmp_path / "out.osm").exists()
    monkeypatch.setenv("SGD_MAX_TAGS_PER_ELEMENT", "5000")
    monkeypatch.setenv("SGD_MAX_REFS_PER_ELEMENT", "1")
    with pytest.raises(InputTooLargeError, match="max_refs_per_element"):
        extract_file(path, BBox(52.9, 9.9, 53.1, 10.1), tmp_path / "out.osm")


def test_kept_nodes_are_picked_in_python_when_osmiums_id_set_would_be_large(
    monaco_pbf: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import sgd.osm.pbf as pbf

    box = MONACO_BOXES[0]
    expected, stats = _generic(monaco_pbf, box, Selection())
    assert pbf._id_filter_bytes({1, 2, 2**25 + 1}) == 2 * (4 << 20)
    monkeypatch.setattr(pbf, "_ID_FILTER_MAX_BYTES", 4 << 20)
    clipper = Clipper(box, Selection())
    scan_pbf(clipper, str(monaco_pbf), name="monaco")
    assert list(output_pbf(clipper, str(monaco_pbf), name="monaco")) == expected
    assert clipper.stats.as_dict() == stats


def test_bad_pbf_files_are_one_line_errors(park_pbf: Path, tmp_path: Path) -> None:
    """Read and clipped (``sgd fetch --source``): a bad first data blob was a RuntimeError."""
    good = park_pbf.read_bytes()
    bad = {
        "garbage": b"\x00\x00\x00\x0d\x0a\x09OSMHeader\x18\x10" + bytes(range(50)),
        "second-blob-type": good.replace(b"OSMData", b"OSMDaXa", 1),
        "truncated": good[: len(good) // 2],
    }
    for kind, data in bad.items():
        path = tmp_path / f"{kind}.osm.pbf"
        path.write_bytes(data)
        with pytest.raises(InputError, match="cannot read PBF"):
            read_osm(path)
        with pytest.raises(InputError, match="cannot read PBF"):
            clipper = Clipper(BBox(53.55, 10.02, 53.56, 10.03), Selection())
            scan_pbf(clipper, str(path), name=path.name)
            list(output_pbf(clipper, str(path), name=path.name))


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="counts descriptors in /proc")
def test_a_file_that_is_not_pbf_leaves_no_descriptor_open(tmp_path: Path) -> None:
    """libosmium leaves a file's descriptor open when it cannot decode it (a fuzz run ran out of
    them); the header, where a file that is not PBF fails, is decoded from memory."""
    path = tmp_path / "garbage.osm.pbf"
    descriptors = len(list(Path("/proc/self/fd").iterdir()))
    for i in range(30):
        path.write_bytes(b"\x00\x00\x00\x0d\x0a\x09OSMHeader\x18" + bytes([i]) + bytes(range(50)))
        with pytest.raises(InputError, match="cannot read PBF"):
            read_osm(path)
    path.write_bytes(b"<osm>not pbf</osm>" * 10)
    for _ in range(30):
        with pytest.raises(InputError):
            list(iter_pbf(str(path), name=path.name))
    assert len(list(Path("/proc/self/fd").iterdir())) == descriptors
