"""Selecting what navigation needs and cutting an area out of OSM data (P-10).

One :class:`Selection` describes the content of an operating area — walkable
highway ways (minus excluded kinds, the thesis excluded ``secondary``), address
carriers (nodes, buildings, relations, entrances), named places (shops, banks,
stations …: :data:`sgd.osm.tags.PLACE_KEYS`), barriers, kerbs, crossings
and trees — and is used both to build the Overpass query and to filter a local
extract, so that both paths give the same kind of file.

Border rule (documented choice): only nodes inside the area are kept. A way is
cut down to its runs of consecutive inside nodes; runs of fewer than two nodes
are dropped. The first run keeps the way's id; every further run becomes a new
way with a negative id (JOSM's convention for new objects) and the tag
``sgd:split_from=<original id>``. A closed way whose closing node is inside is
treated as a ring, so a building cut by the border stays one piece when it can.
Relations are kept when at least one member is kept; their member lists are
left as they are (references to members outside the area stay, as in any
extract, and JOSM shows such relations as incomplete).
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

from sgd.errors import InputError
from sgd.geo import Area
from sgd.osm.model import Element, Node, Relation, Way
from sgd.osm.tags import PLACE_KEYS, STATION_PUBLIC_TRANSPORT, STATION_RAILWAY

__all__ = [
    "DEFAULT_SELECTION",
    "SPLIT_ID_START",
    "ClipStats",
    "Clipper",
    "Selection",
    "Selector",
    "split_way",
]

log = logging.getLogger(__name__)

#: Ids given to the extra pieces of ways cut by the border count down from here.
SPLIT_ID_START = -(10**15)
_NODE_BATCH = 8192


@dataclass(frozen=True, slots=True)
class Selector:
    """``type[key]`` or ``type[key=value]``, as in Overpass QL."""

    type: str  # "node" | "way" | "relation"
    key: str
    value: str | None = None

    def matches(self, tags: dict[str, str]) -> bool:
        found = tags.get(self.key)
        if found is None:
            return False
        return self.value is None or found == self.value

    def ql(self) -> str:
        if self.value is None:
            return f'{self.type}["{self.key}"]'
        return f'{self.type}["{self.key}"="{self.value}"]'


_EXTRA_SELECTORS = (
    # address carriers (SPEC §5: addresses live on buildings, relations and nodes)
    Selector("node", "addr:housenumber"),
    Selector("node", "addr:housename"),
    Selector("way", "addr:housenumber"),
    Selector("way", "addr:housename"),
    Selector("relation", "addr:housenumber"),
    Selector("relation", "addr:housename"),
    Selector("way", "building"),
    Selector("relation", "building"),
    Selector("node", "entrance"),
    # obstacles and what the robot must know about at a position
    Selector("node", "barrier"),
    Selector("way", "barrier"),
    Selector("node", "kerb"),
    Selector("node", "highway", "crossing"),
    Selector("node", "crossing"),
    Selector("node", "natural", "tree"),
    # named places as destinations (sgd.map.addresses.place_kind): POIs and their buildings
    *(Selector(kind, key) for key in PLACE_KEYS for kind in ("node", "way")),
    *(Selector("node", "railway", value) for value in sorted(STATION_RAILWAY)),
    *(
        Selector(kind, "public_transport", value)
        for value in sorted(STATION_PUBLIC_TRANSPORT)
        for kind in ("node", "way")
    ),
)


@dataclass(frozen=True, slots=True)
class Selection:
    """What to take from OSM for an operating area.

    Parameters
    ----------
    exclude_highway
        ``highway`` values never taken (thesis: ``secondary``).
    everything
        Take every element in the area instead (no filtering).
    """

    exclude_highway: tuple[str, ...] = ("secondary",)
    everything: bool = False
    extra: tuple[Selector, ...] = _EXTRA_SELECTORS

    def selects(self, element: Element) -> bool:
        """Whether the element itself is selected (not counting nodes pulled in by ways)."""
        if self.everything:
            return True
        tags = element.tags
        if element.type == "way":
            highway = tags.get("highway")
            if highway is not None and highway not in self.exclude_highway:
                return True
        return any(s.type == element.type and s.matches(tags) for s in self.extra)

    def ql_statements(self, area_filter: str) -> list[str]:
        """Overpass QL statements, each restricted by ``area_filter`` (e.g. ``(S,W,N,E)``)."""
        if self.everything:
            return [f"nwr{area_filter};"]
        highway = 'way["highway"]'
        if self.exclude_highway:
            pattern = "|".join(_ql_regex_escape(v) for v in self.exclude_highway)
            highway += f'["highway"!~"^({pattern})$"]'
        return [f"{highway}{area_filter};"] + [f"{s.ql()}{area_filter};" for s in self.extra]


def _ql_regex_escape(value: str) -> str:
    return "".join("\\\\" + c if c in r".^$*+?()[]{}|\\" else c for c in value).replace('"', '\\"')


DEFAULT_SELECTION = Selection()


@dataclass(slots=True)
class ClipStats:
    """Counts of what clipping kept and dropped."""

    nodes_in: int = 0
    nodes_kept: int = 0
    ways_in: int = 0
    ways_kept: int = 0
    ways_cut: int = 0  # kept but shortened by the border
    ways_split: int = 0  # extra pieces created
    relations_in: int = 0
    relations_kept: int = 0
    relations_dropped: int = 0  # selected, but none of their members is in the area (or the input)
    unselected: int = 0

    def as_dict(self) -> dict[str, int]:
        return {name: getattr(self, name) for name in self.__slots__}  # type: ignore[attr-defined]


def split_way(way: Way, inside: Callable[[int], bool]) -> list[list[int]]:
    """The runs of consecutive inside nodes of a way, each with at least two nodes.

    A closed way whose first node is inside is treated as a ring: the run at its
    end and the run at its start are joined.
    """
    runs: list[list[int]] = []
    current: list[int] = []
    for ref in way.nodes:
        if inside(ref):
            current.append(ref)
        else:
            if current:
                runs.append(current)
            current = []
    if current:
        runs.append(current)
    if way.is_closed and len(runs) > 1 and inside(way.nodes[0]):
        # the last run ends with the closing node, the first starts with it
        first, last = runs[0], runs.pop()
        runs[0] = last + first[1:]
    return [run for run in runs if len(run) >= 2]


@dataclass
class Clipper:
    """Cut elements to an area and a selection.

    Use :meth:`scan` on every element (first pass), then :meth:`output` with the
    nodes again (second pass): the first pass learns which nodes lie inside and
    which are needed by the selected ways; the second yields the kept nodes
    followed by the kept ways and relations. Memory grows with what is kept,
    not with the input.
    """

    area: Area
    selection: Selection = DEFAULT_SELECTION
    stats: ClipStats = field(default_factory=ClipStats)

    def __post_init__(self) -> None:
        self._inside: set[int] = set()
        self._wanted_nodes: set[int] = set()
        self._ways: list[Way] = []
        self._kept_way_ids: set[int] = set()
        self._relations: list[Relation] = []
        self._kept_relation_ids: set[int] = set()
        self._dropped_ids: list[int] = []
        self._deferred: list[Relation] = []
        self._seq: dict[int, int] = {}
        self._batch: list[Node] = []
        self._split_ids = itertools.count(SPLIT_ID_START, -1)

    def reset(self) -> None:
        """Forget a first pass begun (a reader that gives up and starts again)."""
        self.stats = ClipStats()
        self.__post_init__()

    # -- first pass ---------------------------------------------------------------------

    def scan(self, elements: Iterable[Element]) -> None:
        """First pass over all elements."""
        seen_other = False
        for element in elements:
            if element.type == "node":
                if seen_other:
                    raise InputError(
                        f"node {element.id} comes after ways or relations: the input must list nodes first "
                        "(sort it, e.g. with 'osmium sort')"
                    )
                self._batch.append(element)  # type: ignore[arg-type]
                if len(self._batch) >= _NODE_BATCH:
                    self._flush_nodes()
            elif element.type == "way":
                seen_other = True
                self._flush_nodes()
                self._scan_way(element)  # type: ignore[arg-type]
            else:
                seen_other = True
                self._flush_nodes()
                self._scan_relation(element)  # type: ignore[arg-type]
        self._flush_nodes()
        self._finish_relations()

    def _flush_nodes(self) -> None:
        batch = self._batch
        if not batch:
            return
        self.add_nodes(
            [n.id for n in batch],
            [n.lat for n in batch],
            [n.lon for n in batch],
            [self.selection.selects(n) for n in batch],
        )
        batch.clear()

    # The first pass in pieces, for readers that filter before Python (sgd.osm.pbf): nodes
    # first, then ways and relations in file order, then finish().

    def add_nodes(self, ids: list[int], lats: list[float], lons: list[float], selected: list[bool]) -> None:
        """Count nodes as read; those inside the area are known as inside, selected ones as wanted."""
        self.stats.nodes_in += len(ids)
        if not ids:
            return
        mask = self.area.contains_many(lats, lons)
        for node_id, ok, wanted in zip(ids, mask.tolist(), selected, strict=True):
            if ok:
                self._inside.add(node_id)
                if wanted:
                    self._wanted_nodes.add(node_id)

    def count_nodes(self, count: int) -> None:
        """Count nodes as read that the reader knows are unselected and no longer needed."""
        self.stats.nodes_in += count

    def add_inside_nodes(self, ids: Iterable[int]) -> None:
        """Nodes the reader has found inside the area (the ones ways and relations refer to)."""
        self._inside.update(ids)

    def count_outside_way(self, *, selected: bool) -> None:
        """A way the reader found to have no node in the area, without handing it over."""
        self.stats.ways_in += 1
        if not selected:
            self.stats.unselected += 1

    def count_unselected_relation(self) -> None:
        """A relation the reader found unselected without handing it over."""
        self.stats.relations_in += 1
        self.stats.unselected += 1

    def scan_way(self, way: Way) -> None:
        """First pass over one way (its inside nodes known already)."""
        self._scan_way(way)

    def scan_relation(self, rel: Relation) -> None:
        """First pass over one relation (after the ways before it)."""
        self._scan_relation(rel)

    def finish(self) -> None:
        """End the first pass."""
        self._finish_relations()

    def _scan_way(self, way: Way) -> None:
        self.stats.ways_in += 1
        if not self.selection.selects(way):
            self.stats.unselected += 1
            return
        runs = split_way(way, self._inside.__contains__)
        if not runs:
            return
        self.stats.ways_kept += 1
        if len(runs[0]) != len(way.nodes) or len(runs) > 1:
            self.stats.ways_cut += 1
        self._ways.append(Way(way.id, runs[0], way.tags, way.meta))
        self._kept_way_ids.add(way.id)
        self._wanted_nodes.update(runs[0])
        for run in runs[1:]:
            self.stats.ways_split += 1
            tags = {**way.tags, "sgd:split_from": str(way.id)}
            self._ways.append(Way(next(self._split_ids), run, tags, {}))
            self._wanted_nodes.update(run)

    def _has_kept_member(self, rel: Relation) -> bool:
        return any(
            (m.type == "node" and m.ref in self._inside)
            or (m.type == "way" and m.ref in self._kept_way_ids)
            or (m.type == "relation" and m.ref in self._kept_relation_ids)
            for m in rel.members
        )

    def _scan_relation(self, rel: Relation) -> None:
        self.stats.relations_in += 1
        if not self.selection.selects(rel):
            self.stats.unselected += 1
            return
        if self._has_kept_member(rel):
            self._seq[rel.id] = self.stats.relations_in
            self._keep_relation(rel)
        elif any(m.type == "relation" for m in rel.members):
            # may refer to a relation further on: decide at the end
            self._seq[rel.id] = self.stats.relations_in
            self._deferred.append(rel)
        else:
            self._note_dropped(rel)

    def _note_dropped(self, rel: Relation) -> None:
        self.stats.relations_dropped += 1
        if len(self._dropped_ids) < 10:
            self._dropped_ids.append(rel.id)

    def _keep_relation(self, rel: Relation) -> None:
        self._relations.append(rel)
        self._kept_relation_ids.add(rel.id)
        for m in rel.members:
            if m.type == "node" and m.ref in self._inside:
                self._wanted_nodes.add(m.ref)

    def _finish_relations(self) -> None:
        # Relations may refer to relations listed later; repeat until nothing changes.
        changed = True
        while changed and self._deferred:
            changed = False
            for rel in list(self._deferred):
                if self._has_kept_member(rel):
                    self._keep_relation(rel)
                    self._deferred.remove(rel)
                    changed = True
        for rel in self._deferred:
            self._note_dropped(rel)
        self._deferred.clear()
        if self.stats.relations_dropped and self.selection.everything:  # --all: a user asked for every element
            shown = ", ".join(map(str, self._dropped_ids))
            more = "" if self.stats.relations_dropped <= len(self._dropped_ids) else ", …"
            log.warning(
                "dropped %d relation(s) none of whose members is in the area or the input (%s%s)",
                self.stats.relations_dropped,
                shown,
                more,
            )
        # deferred relations were kept late: restore the input order
        self._relations.sort(key=lambda r: self._seq[r.id])
        self._seq.clear()
        self.stats.relations_kept = len(self._relations)

    # -- second pass --------------------------------------------------------------------

    def keeps_node(self, node_id: int) -> bool:
        """Whether the node is part of the output (valid after :meth:`scan`)."""
        if self.selection.everything:
            return node_id in self._inside
        return node_id in self._wanted_nodes

    def kept_node_ids(self) -> set[int]:
        """Ids of the nodes the output keeps (valid after the first pass, selection not ``everything``)."""
        return set(self._wanted_nodes)

    def kept_ways_and_relations(self) -> Iterator[Element]:
        """The kept ways, then the kept relations (what follows the nodes in the output)."""
        yield from self._ways
        yield from self._relations

    def output(self, elements: Iterable[Element]) -> Iterator[Element]:
        """Second pass: the kept nodes of ``elements`` (in their order), then ways and relations."""
        for element in elements:
            if element.type != "node":
                break  # nodes come first in OSM files; the rest is known already
            if self.keeps_node(element.id):
                self.stats.nodes_kept += 1
                yield element
        yield from self.kept_ways_and_relations()
