"""Reading ``.osm.pbf`` with osmium's C++ reader, filters and location index.

Two ways in:

- :func:`iter_pbf` turns every object of a file into sgd's model
  (:class:`~sgd.osm.model.Node` …) — what :class:`~sgd.osm.io.OsmReader` yields for a
  PBF file, with the input limits (tags, references, value lengths) checked on the way.
- :func:`scan_pbf` / :func:`output_pbf` run a :class:`~sgd.osm.extract.Clipper` over a
  PBF file with as little Python per element as the clip allows (``sgd fetch --source
  X.osm.pbf``): osmium stores every node's location in its C++ index and hands Python only
  the nodes whose *keys* the selection can want (``osmium.filter.KeyFilter``), then the
  ways and relations; the second pass gets only the kept nodes (``osmium.filter.IdFilter``).
  Untagged nodes — most of a file — never become Python objects at all.

The result is the one the element-by-element path gives (tests/test_pbf.py compares both
on Monaco), with one difference: the PBF path reads nodes before ways whatever the file's
order, so an unsorted PBF file is clipped instead of refused.
"""

from __future__ import annotations

import logging
import sys
from array import array
from collections.abc import Iterator
from datetime import datetime
from typing import Any

import numpy as np
import osmium

from sgd.errors import InputError, OsmParseError
from sgd.inputlimits import InputLimits, current_limits
from sgd.osm.extract import Clipper, Selection, Selector
from sgd.osm.model import Bounds, Element, ElementType, Member, Node, OsmHeader, Relation, Way

__all__ = ["iter_pbf", "output_pbf", "read_pbf_header", "scan_pbf"]

log = logging.getLogger(__name__)

_MEMBER_KINDS: dict[str, ElementType] = {"n": "node", "w": "way", "r": "relation"}
#: Bytes per entry of osmium's ``sparse_mem_array`` location index (a 64-bit id and a
#: 2 × 32-bit location): its ``used_memory()`` divided by this is the number of nodes read.
_SPARSE_ENTRY_BYTES = 16
_PRECISION = 10_000_000.0  # osmium's fixed-point coordinates: 1e-7 degrees
_NATIVE_WKB = sys.byteorder == "little"  # osmium's WKB is little-endian (its first byte is 01)
_MISSING = 2_000_000_000  # 200°: no area holds it
_ID_CHUNK_BITS = 25
_ID_CHUNK_BYTES = 4 << 20
#: Above this the kept nodes are picked in Python (slower, but memory stays that of the area).
_ID_FILTER_MAX_BYTES = 256 << 20


def read_pbf_header(path: str, *, name: str) -> OsmHeader:
    """The file's header: generator and bounding box, as :class:`OsmHeader`."""
    return _read_header(path, name)[0]


def _read_header(path: str, name: str) -> tuple[OsmHeader, bool]:
    """The header, and whether the file is a history file (may hold deleted objects).

    Decoded from the file's first blob in memory, not from the file: libosmium (2.23, pyosmium
    4.3) leaves a file's descriptor open when it cannot decode it, and a file that is not PBF
    at all (the commonest bad input) fails at its header. Descriptors leak still where a
    later blob is bad (one per such file; docs/hardening.md).
    """
    try:
        buffer = osmium.io.FileBuffer(_first_blob(path), "pbf")
        reader = osmium.io.Reader(buffer, osmium.osm.osm_entity_bits.NOTHING)
        try:
            pbf_header = reader.header()
        finally:
            reader.close()
    except RuntimeError as exc:
        raise OsmParseError(f"cannot read PBF: {exc}", source=name) from None
    header = OsmHeader(attrs={"version": "0.6"})
    generator = pbf_header.get("generator")
    if generator:
        header.attrs["generator"] = generator
    box = pbf_header.box()
    if box.valid():
        header.bounds = Bounds(box.bottom_left.lat, box.bottom_left.lon, box.top_right.lat, box.top_right.lon)
    return header, bool(pbf_header.has_multiple_object_versions)


#: The PBF format's limits: a BlobHeader below 64 KiB, a Blob below 32 MiB.
_MAX_BLOB_HEADER = 64 << 10
_MAX_BLOB = 32 << 20


def _first_blob(path: str) -> bytes:
    """The bytes of a PBF file's first blob (its header), framed by the BlobHeader's ``datasize``.

    Where the framing cannot be read, the first 64 KiB, for osmium to name the problem.
    """
    with open(path, "rb") as file:
        head = file.read(4 + _MAX_BLOB_HEADER)
        size = int.from_bytes(head[:4], "big")
        datasize = _blob_header_datasize(head[4 : 4 + size]) if 0 < size <= _MAX_BLOB_HEADER else None
        if datasize is None or not 0 <= datasize <= _MAX_BLOB:
            return head
        end = 4 + size + datasize
        return head[:end] if end <= len(head) else head + file.read(end - len(head))


def _blob_header_datasize(data: bytes) -> int | None:
    """Field 3 (``datasize``, a varint) of a BlobHeader message; None where it is not there."""
    at = 0
    while at < len(data):
        key, at = _varint(data, at)
        if key is None:
            return None
        field, wire = key >> 3, key & 7
        if wire == 0:
            value, at = _varint(data, at)
            if value is None:
                return None
            if field == 3:
                return value
        elif wire == 2:
            length, at = _varint(data, at)
            if length is None:
                return None
            at += length
        else:
            return None
    return None


def _varint(data: bytes, at: int) -> tuple[int | None, int]:
    """A protobuf varint at ``at``: its value (None if cut off or too long) and the next offset."""
    value = shift = 0
    while at < len(data) and shift < 64:
        byte = data[at]
        at += 1
        value |= (byte & 0x7F) << shift
        if not byte & 0x80:
            return value, at
        shift += 7
    return None, at


class _Converter:
    """osmium objects → sgd elements, checking the input limits (one per file)."""

    def __init__(self, name: str, limits: InputLimits, *, history: bool = True) -> None:
        self.name = name
        # Only a history file holds deleted or invisible objects (PBF's HistoricalInformation).
        self.history = history
        self.limits = limits
        self.deleted = 0
        # OSM objects share timestamps (one per changeset and upload): format each once.
        self._stamps: dict[datetime, str] = {}

    def meta(self, obj: Any) -> dict[str, str]:
        meta: dict[str, str] = {}
        version = obj.version
        if version:
            meta["version"] = str(version)
            ts = obj.timestamp
            if ts is not None:
                text = self._stamps.get(ts)
                if text is None:
                    text = ts.strftime("%Y-%m-%dT%H:%M:%SZ") if ts.year > 1970 else ""
                    if len(self._stamps) < 65536:
                        self._stamps[ts] = text
                if text:
                    meta["timestamp"] = text
            changeset = obj.changeset
            if changeset:
                meta["changeset"] = str(changeset)
            uid = obj.uid
            if uid:
                meta["uid"] = str(uid)
                meta["user"] = obj.user
        return meta

    def tags(self, obj: Any, what: str) -> dict[str, str]:
        taglist = obj.tags
        if not len(taglist):
            return {}
        limits = self.limits
        if len(taglist) > limits.max_tags_per_element:
            raise limits.exceeded("max_tags_per_element", f"{self.name}: {what}: tags")
        tags = dict(taglist)  # osmium's Tag is a (k, v) named tuple
        longest = limits.max_value_chars
        if any(len(k) > longest or len(v) > longest for k, v in tags.items()):
            raise limits.exceeded("max_value_chars", f"{self.name}: {what}: a tag is longer")
        return tags

    def skipped(self, obj: Any) -> bool:
        if self.history and (obj.deleted or not obj.visible):
            self.deleted += 1
            return True
        return False

    def node(self, obj: Any) -> Node | None:
        if self.skipped(obj):
            return None
        loc = obj.location
        if not loc.valid():
            raise OsmParseError(f"node {obj.id} has an invalid location", source=self.name)
        return Node(obj.id, loc.lat, loc.lon, self.tags(obj, f"node {obj.id}"), self.meta(obj))

    def way(self, obj: Any) -> Way | None:
        if self.skipped(obj):
            return None
        nodes = obj.nodes
        if len(nodes) > self.limits.max_refs_per_element:
            raise self.limits.exceeded("max_refs_per_element", f"{self.name}: way {obj.id}: node references")
        return Way(obj.id, [n.ref for n in nodes], self.tags(obj, f"way {obj.id}"), self.meta(obj))

    def relation(self, obj: Any) -> Relation | None:
        if self.skipped(obj):
            return None
        members = obj.members
        if len(members) > self.limits.max_refs_per_element:
            raise self.limits.exceeded("max_refs_per_element", f"{self.name}: relation {obj.id}: members")
        longest = self.limits.max_value_chars
        kept: list[Member] = []
        for m in members:
            if len(m.role) > longest:
                raise self.limits.exceeded("max_value_chars", f"{self.name}: relation {obj.id}: a role is longer")
            kept.append(Member(_MEMBER_KINDS[m.type], m.ref, m.role))
        return Relation(obj.id, kept, self.tags(obj, f"relation {obj.id}"), self.meta(obj))

    def element(self, obj: Any) -> Element | None:
        if obj.is_node():
            return self.node(obj)
        if obj.is_way():
            return self.way(obj)
        if obj.is_relation():
            return self.relation(obj)
        return None


def iter_pbf(path: str, *, name: str, deleted: list[int] | None = None) -> Iterator[Element]:
    """Every node, way and relation of a PBF file as sgd elements, in file order.

    Parameters
    ----------
    path
        A PBF file on disk.
    name
        How messages name the file.
    deleted
        If given, a one-element list that receives the number of deleted or invisible
        objects skipped (history files).

    Raises
    ------
    OsmParseError
        The file is not readable PBF, or a node has no valid location.
    InputTooLargeError
        An element exceeds the input limits (:mod:`sgd.inputlimits`).
    """
    convert = _Converter(name, current_limits(), history=_read_header(path, name)[1])
    try:
        for obj in osmium.FileProcessor(path):
            element = convert.element(obj)
            if element is not None:
                yield element
    except RuntimeError as exc:
        raise OsmParseError(f"cannot read PBF: {exc}", source=name) from None
    finally:
        if deleted is not None:
            deleted[0] = convert.deleted


def _wanted_keys(clipper: Clipper, kind: str) -> list[str]:
    extra: tuple[Selector, ...] = clipper.selection.extra
    keys = {s.key for s in extra if s.type == kind}
    if kind == "way":
        keys.add("highway")
    return sorted(keys)


def scan_pbf(clipper: Clipper, path: str, *, name: str) -> OsmHeader:
    """The clipper's first pass over a PBF file, filtering inside osmium (see the module docs).

    Parameters
    ----------
    clipper
        A fresh clipper whose selection is not ``everything`` (that keeps every node
        inside the area, so every node must be looked at: use :func:`iter_pbf` then).
    path
        A PBF file on disk.
    name
        How messages name the file.

    Returns
    -------
    OsmHeader
        The file's header.
    """
    if clipper.selection.everything:
        raise ValueError("clipper: scan_pbf needs a selection; for everything use Clipper.scan(iter_pbf(...))")
    header, history = _read_header(path, name)
    if not _first_node_is_negative(path, name):
        try:
            _scan_filtered(clipper, path, name, history)
            return header
        except _NegativeIds:
            clipper.reset()
    # osmium's location index holds no negative ids (JOSM's new objects): every element through Python
    clipper.scan(iter_pbf(path, name=name))
    return header


class _NegativeIds(Exception):
    """The file has nodes with negative ids, which osmium's location index cannot hold."""


def _first_node_is_negative(path: str, name: str) -> bool:
    # osmium sorts negative ids before positive ones: a sorted file with any starts with one
    try:
        for obj in osmium.FileProcessor(path, osmium.osm.NODE):
            return bool(obj.id < 0)
    except RuntimeError as exc:
        raise OsmParseError(f"cannot read PBF: {exc}", source=name) from None
    return False


def _scan_filtered(clipper: Clipper, path: str, name: str, history: bool) -> None:
    convert = _Converter(name, current_limits(), history=history)
    area = clipper.area
    index = osmium.index.create_map("sparse_mem_array")
    node_keys = _wanted_keys(clipper, "node")
    try:
        # Pass 1a, nodes: every location goes into osmium's index; Python sees only the nodes
        # carrying a key some selector asks for.
        nodes = osmium.FileProcessor(path, osmium.osm.NODE).with_locations(index)  # type: ignore[arg-type]  # a LocationTable is a storage too
        # no node selector: a filter on an impossible key lets no node through to Python
        nodes.with_filter(osmium.filter.KeyFilter(*(node_keys or ["\x00"])))
        ids: list[int] = []
        lats: list[float] = []
        lons: list[float] = []
        selected: list[bool] = []
        selection = clipper.selection
        obj: Any
        for obj in nodes:
            if convert.skipped(obj):
                continue
            if obj.id < 0:
                raise _NegativeIds
            loc = obj.location
            if not loc.valid():
                raise OsmParseError(f"node {obj.id} has an invalid location", source=name)
            ids.append(obj.id)
            lats.append(loc.lat)
            lons.append(loc.lon)
            selected.append(_selects(obj.tags, selection, "node"))
        clipper.add_nodes(ids, lats, lons, selected)
        # the nodes Python never saw count as read too (ClipStats.nodes_in is every node)
        clipper.count_nodes(index.used_memory() // _SPARSE_ENTRY_BYTES - len(ids) - convert.deleted)

        # Pass 1b, ways and relations, with their nodes' locations filled in by osmium (which reads
        # the nodes again in C++ and drops them before Python).
        ways = osmium.FileProcessor(path).with_locations()
        ways.with_filter(osmium.filter.EntityFilter(osmium.osm.WAY | osmium.osm.RELATION))
        factory = osmium.geom.WKBFactory()
        for obj in ways:
            if obj.is_way():
                if convert.skipped(obj):
                    continue
                inside = _way_inside(factory, obj, area, index, ways.node_location_storage)
                if inside is None:  # no node in the area: the way is dropped whatever its tags
                    clipper.count_outside_way(selected=_selects(obj.tags, clipper.selection, "way"))
                    continue
                way = convert.way(obj)
                assert way is not None
                clipper.add_inside_nodes(ref for ref, ok in zip(way.nodes, inside, strict=True) if ok)
                clipper.scan_way(way)
            elif obj.is_relation():
                if not _selects(obj.tags, clipper.selection, "relation"):
                    if not convert.skipped(obj):
                        clipper.count_unselected_relation()
                    continue
                relation = convert.relation(obj)
                if relation is not None:
                    _mark_inside_members(clipper, area, index, relation)
                    clipper.scan_relation(relation)
        clipper.finish()
    except RuntimeError as exc:
        raise OsmParseError(f"cannot read PBF: {exc}", source=name) from None


def _selects(taglist: Any, selection: Selection, kind: str) -> bool:
    """``selection.selects`` on osmium's tag list, asking it only for the keys the selectors name."""
    if kind == "way":
        highway = taglist.get("highway")
        if highway is not None and highway not in selection.exclude_highway:
            return True
    for selector in selection.extra:
        if selector.type == kind:
            found = taglist.get(selector.key)
            if found is not None and (selector.value is None or found == selector.value):
                return True
    return False


def _way_inside(factory: Any, obj: Any, area: Any, index: Any, locations: Any) -> list[bool] | None:
    """Per node of the way whether it lies in the area; None if none does.

    The coordinates come from osmium's WKB of the way (one C++ call, read by numpy), so a
    way far from the area costs no Python per node.
    """
    try:
        wkb = factory.create_linestring(obj, osmium.geom.use_nodes.ALL)
    except (RuntimeError, osmium.InvalidLocationError):
        return _way_inside_slowly(obj, area, index, locations)  # a node missing, or fewer than 2
    if not _NATIVE_WKB:  # a big-endian machine: read the coordinates the slow way
        return _way_inside_slowly(obj, area, index, locations)
    coords = array("d", bytes.fromhex(wkb)[9:])  # lon, lat, lon, lat … (osmium writes native order)
    lats = coords[1::2]
    lons = coords[0::2]
    south, west, north, east = area.bounds
    # most ways of a city extract lie far from a small area: their envelope says so without numpy
    if min(lats) > north or max(lats) < south or min(lons) > east or max(lons) < west:
        return None
    mask = area.contains_many(np.frombuffer(lats), np.frombuffer(lons))
    if not mask.any():
        return None
    return mask.tolist()  # type: ignore[no-any-return]


def _way_inside_slowly(obj: Any, area: Any, index: Any, locations: Any) -> list[bool] | None:
    refs = [n.ref for n in obj.nodes]
    ys, xs = _way_locations(locations, refs)
    for ref, y in zip(refs, ys, strict=True):
        if y == _MISSING and _has_node(index, ref):
            raise InputError(
                f"node {ref} comes after way {obj.id}: the input must list nodes first (sort it, e.g. with 'osmium sort')"
            )
    if not refs:
        return None
    lat = np.asarray(ys, dtype=np.float64) / _PRECISION
    lon = np.asarray(xs, dtype=np.float64) / _PRECISION
    mask = area.contains_many(lat, lon)
    return mask.tolist() if mask.any() else None  # type: ignore[no-any-return]


def _has_node(index: Any, ref: int) -> bool:
    try:
        index.get(ref)
    except KeyError:
        return False
    return True


def _way_locations(index: Any, refs: list[int]) -> tuple[list[int], list[int]]:
    """The fixed-point (1e-7°) coordinates of the refs; a missing node gets an impossible latitude."""
    ys: list[int] = []
    xs: list[int] = []
    get = index.get
    for ref in refs:
        if ref < 0:
            raise _NegativeIds
        try:
            loc = get(ref)
        except KeyError:  # a node the file does not hold: outside every area
            ys.append(_MISSING)
            xs.append(_MISSING)
            continue
        if not loc.valid():
            ys.append(_MISSING)
            xs.append(_MISSING)
            continue
        ys.append(loc.y)
        xs.append(loc.x)
    return ys, xs


def _inside_refs(area: Any, refs: list[int], ys: list[int], xs: list[int]) -> list[int]:
    # y / 1e7 in double precision is exactly osmium's Location.lat (libosmium divides likewise)
    lat = np.asarray(ys, dtype=np.float64) / _PRECISION
    lon = np.asarray(xs, dtype=np.float64) / _PRECISION
    mask = area.contains_many(lat, lon)
    return [ref for ref, ok in zip(refs, mask.tolist(), strict=True) if ok]


def _mark_inside_members(clipper: Clipper, area: Any, index: Any, relation: Relation) -> None:
    refs = [m.ref for m in relation.members if m.type == "node"]
    if refs:
        ys, xs = _way_locations(index, refs)
        clipper.add_inside_nodes(_inside_refs(area, refs, ys, xs))


def _id_filter_bytes(ids: set[int]) -> int:
    """Memory of osmium's IdFilter (IdSetDense: one 4 MiB chunk per 2^25 ids of range touched)."""
    return len({i >> _ID_CHUNK_BITS for i in ids}) * _ID_CHUNK_BYTES


def output_pbf(clipper: Clipper, path: str, *, name: str) -> Iterator[Element]:
    """The clipper's second pass: the kept nodes (osmium passes only them), then ways and relations."""
    convert = _Converter(name, current_limits(), history=_read_header(path, name)[1])
    wanted = clipper.kept_node_ids()
    try:
        if wanted:
            nodes = osmium.FileProcessor(path, osmium.osm.NODE)
            # osmium's IdFilter takes unsigned ids, and its bit set costs 4 MiB per 2^25 ids of
            # range touched (OSM's node ids span ~400 such ranges): with negative ids, or when
            # the set would pass _ID_FILTER_MAX_BYTES, Python looks at every node instead
            in_python = min(wanted) < 0 or _id_filter_bytes(wanted) > _ID_FILTER_MAX_BYTES
            if not in_python:
                nodes.with_filter(osmium.filter.IdFilter(wanted))
            for obj in nodes:
                if in_python and obj.id not in wanted:
                    continue
                node = convert.node(obj)
                if node is not None:
                    clipper.stats.nodes_kept += 1
                    yield node
    except RuntimeError as exc:
        raise OsmParseError(f"cannot read PBF: {exc}", source=name) from None
    yield from clipper.kept_ways_and_relations()
