"""Street addresses as destinations (P-8): from OSM carriers to routable nodes, the address
list files, and loose lookup of what a user types.

Resolution (:func:`addresses_from_osm`)
---------------------------------------
Address carriers are nodes, ways and multipolygon/building relations with ``addr:housenumber``
or ``addr:housename`` (street from ``addr:street``, else ``addr:place``). Each gets the
routable nodes to use (nodes of walkable ways):

- a building (way or relation) with entrances (``entrance=*`` nodes on its outline, minus
  ``emergency``/``exit``, minus entrances carrying another address): one node per entrance,
  the entrance itself when it lies on a walkable way, else the routable node nearest to it;
  ``entrance=main`` first;
- an entrance node carrying the address: itself, or the routable node nearest to it;
- a node inside a building with entrances (a shop, an office): that building's entrances;
- anything else, or when no entrance is close enough: the routable node nearest to the
  carrier's outline (the building's edge, where its doors are), or to the node;
- never an obstacle on the centreline (a ``barrier=lift_gate`` node carrying the address: a
  route cannot end on it), but the routable node nearest to it;
- when all of these lie on a small part of the network cut off from the rest, also the nearest
  way of the largest part, within ``max_distance_m`` and with no car road that is not walked
  in between (a pedestrian area mapped beside a street, not joined to it): its node nearest to
  the door, with the way's point nearest to the door as that node's door (where the route ends).

Distances are metric (:class:`sgd.geo.LocalFrame`), searched with a shapely STRtree. Nodes only
on ways meeting ``snap_exclude`` (underground corridors, indoor ways) are not used for the
nearest-node search. A node farther than ``max_distance_m`` from its carrier is not used; an
address left without nodes is reported (:attr:`AddressResolution.too_far`), not listed.

House numbers: ``37,39`` (or ``;``) are two addresses. A range ``5-21`` is listed as written
(``Berliner Tor 5-21``) and expanded: both ends of the same parity → every second number
(German streets number one side odd, the other even), else every number. An expanded number
that has a carrier of its own (``Berliner Tor 5`` is a building) uses only that one.
``addr:housename`` gives one more address, ``Street Name`` (or the name alone without a street).

Files (docs/tags.md)
--------------------
``.adr``: ``# Address list`` then ``Berliner Tor 21 : 313339524`` lines (readers also take the
thesis program's ``lat,lon`` instead of a node id). ``.json``: ``{"addresses": [...]}`` (readers
also take the prototype's ``{"addresslist": [{"address", "nodes"}]}``).

Lookup (:class:`AddressBook`)
-----------------------------
Exact text, then loose (case, ``ß``/``ss``, umlauts/``ue``, ``Straße``/``Str.``/``strasse``,
spaces, hyphens, ``13 A``/``13a``), then fuzzy on the street name only (rapidfuzz): the house
number must match exactly, so ``Berliner Tor 23`` never silently becomes ``Berliner Tor 21``.
Unknown or ambiguous input raises :class:`AddressNotFoundError` with ranked candidates.
"""

from __future__ import annotations

import itertools
import json
import logging
import math
import re
import unicodedata
from collections.abc import Collection, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Literal

from sgd.errors import InputError, NotFoundError, ParameterError
from sgd.fileio import PathLike, atomic_output
from sgd.geo import LocalFrame
from sgd.osm.model import Node, OsmData, Relation, Way
from sgd.osm.tagmatch import TagCondition, any_condition_holds, condition_from_yaml
from sgd.osm.tags import ALLOWED_BARRIER, ALLOWED_HIGHWAY, PLACE_KEYS, STATION_PUBLIC_TRANSPORT, STATION_RAILWAY

if TYPE_CHECKING:
    from shapely.geometry.base import BaseGeometry


__all__ = [
    "AddressBook",
    "AddressEntry",
    "AddressMatch",
    "AddressNotFoundError",
    "AddressOptions",
    "AddressProblem",
    "AddressResolution",
    "address_key",
    "address_list_json",
    "addresses_from_osm",
    "expand_housenumber",
    "format_adr",
    "parse_address_json",
    "parse_adr",
    "read_address_list",
    "split_address",
    "walkable_way_ids",
    "write_address_list",
]

log = logging.getLogger(__name__)

AddressFormat = Literal["adr", "json"]


class AddressNotFoundError(NotFoundError):
    """No address matches a query (or several match equally well).

    Attributes
    ----------
    query
        What was looked up.
    candidates
        The closest known addresses with their scores (0–100), best first.
    ambiguous
        True when several addresses matched equally well.
    """

    code = "unknown_address"

    def __init__(
        self,
        query: str,
        candidates: Sequence[tuple[str, float]] = (),
        *,
        ambiguous: bool = False,
        distances: Mapping[str, float] | None = None,
    ) -> None:
        self.query = query
        self.candidates = tuple(candidates)
        self.ambiguous = ambiguous
        self.distances = dict(distances or {})
        names = ", ".join(
            f"{name} ({self.distances[name]:.0f} m away)" if name in self.distances else name
            for name, _ in self.candidates
        )
        if ambiguous:
            text = f"address {query!r} is ambiguous: did you mean {names}?"
        elif names:
            text = f"address {query!r} not found; closest: {names}"
        else:
            text = f"address {query!r} not found (no addresses known)"
        super().__init__(text)

    def answer_fields(self) -> dict[str, Any]:
        candidates = [
            {"address": name, "score": round(float(score), 1), "distance_m": self.distances.get(name)}
            for name, score in self.candidates
        ]
        return {"query": self.query, "candidates": candidates, "ambiguous": bool(self.ambiguous)}


# -- options ------------------------------------------------------------------------------------

_DEFAULT_SNAP_EXCLUDE = (
    {"tunnel": ["yes", "culvert"]},
    {"indoor": ["yes", "corridor", "room", "area", "level"]},
    {"layer": {"re": "^-"}},
    {"level": {"re": "^-"}},
)


def _default_snap_exclude() -> tuple[TagCondition, ...]:
    return tuple(condition_from_yaml(c, what="snap_exclude") for c in _DEFAULT_SNAP_EXCLUDE)


@dataclass(frozen=True, slots=True)
class AddressOptions:
    """How addresses are joined to the network.

    Parameters
    ----------
    max_distance_m
        The farthest a routable node may lie from its carrier (entrance, outline, node).
    entrance_exclude
        ``entrance=*`` values that are no way in.
    snap_exclude
        Ways whose nodes are not used for the nearest-node search (tag conditions).
    max_range_span
        House-number ranges spanning more than this are listed as written but not expanded.
    """

    max_distance_m: float = 30.0
    entrance_exclude: tuple[str, ...] = ("emergency", "exit", "no")
    snap_exclude: tuple[TagCondition, ...] = field(default_factory=_default_snap_exclude)
    max_range_span: int = 200

    def __post_init__(self) -> None:
        if not (isinstance(self.max_distance_m, (int, float)) and math.isfinite(self.max_distance_m)):
            raise ParameterError(f"max_distance_m: expected a finite number, got {self.max_distance_m!r}")
        if self.max_distance_m <= 0:
            raise ParameterError(f"max_distance_m: must be positive, got {self.max_distance_m}")
        if self.max_range_span < 0:
            raise ParameterError(f"max_range_span: must be ≥ 0, got {self.max_range_span}")


# -- records ------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class AddressEntry:
    """One address of one carrier and the routable nodes to use for it.

    Attributes
    ----------
    address
        The text: ``"Berliner Tor 21"``.
    street, housenumber, housename
        Its parts, where known.
    nodes
        Routable node ids, best first (may be empty for lists that give positions only).
    lat, lon
        The carrier's position (entrance, node or building centre), where known.
    source
        The carrier, ``"way/27009416"``.
    distance_m
        Metres from the first node to the carrier: to the entrance (0 = the node is the
        entrance), else to the building's outline, or to the address node.
    distances_m
        The same for every node.
    range
        The house-number range this entry was expanded from (``"5-21"``), else None.
    kind
        ``"address"`` for a street address; for a named place what it is (``"station"``,
        ``"bank"``, ``"university"``, …: the value of its main tag).
    doors
        (lat, lon) of the door each node of ``nodes`` serves — a mapped entrance, or the middle
        of the facade side that faces a path — in the order of ``nodes`` (empty: not known).
    """

    address: str
    street: str | None = None
    housenumber: str | None = None
    housename: str | None = None
    nodes: tuple[int, ...] = ()
    lat: float | None = None
    lon: float | None = None
    source: str | None = None
    distance_m: float | None = None
    distances_m: tuple[float, ...] = ()
    range: str | None = None
    kind: str = "address"
    doors: tuple[tuple[float, float], ...] = ()

    def to_json(self) -> dict[str, Any]:
        """The entry as docs/tags.md's JSON object."""
        return {
            "kind": self.kind,
            "doors": [list(d) for d in self.doors],
            "address": self.address,
            "street": self.street,
            "housenumber": self.housenumber,
            "housename": self.housename,
            "nodes": list(self.nodes),
            "lat": self.lat,
            "lon": self.lon,
            "source": self.source,
            "distance_m": self.distance_m,
            "distances_m": list(self.distances_m),
            "range": self.range,
        }


@dataclass(frozen=True, slots=True)
class AddressProblem:
    """An address that could not be given a routable node."""

    address: str
    source: str
    distance_m: float | None  # of the nearest candidate; None when the network is empty

    def to_json(self) -> dict[str, Any]:
        return {"address": self.address, "source": self.source, "distance_m": self.distance_m}


@dataclass(frozen=True, slots=True)
class AddressResolution:
    """The result of :func:`addresses_from_osm`.

    Attributes
    ----------
    entries
        The address list, sorted by street and house number.
    too_far
        Addresses whose nearest routable node is farther than the limit (left out).
    incomplete
        Carriers with a house number but neither street nor place.
    expanded
        Entries added by expanding house-number ranges.
    """

    entries: tuple[AddressEntry, ...]
    too_far: tuple[AddressProblem, ...] = ()
    incomplete: tuple[str, ...] = ()
    expanded: int = 0

    def node_addresses(self) -> dict[int, list[str]]:
        """Routable node id → the addresses that use it (sorted)."""
        table: dict[int, set[str]] = {}
        for entry in self.entries:
            for node in entry.nodes:
                table.setdefault(node, set()).add(entry.address)
        return {node: sorted(names, key=_natural_key) for node, names in sorted(table.items())}

    def summary(self) -> dict[str, Any]:
        """Counts for reports."""
        return {
            "entries": len(self.entries),
            "addresses": len({e.address for e in self.entries}),
            "from_ranges": self.expanded,
            "too_far": [p.to_json() for p in self.too_far],
            "incomplete": list(self.incomplete),
        }


# -- text: splitting, keys, house numbers --------------------------------------------------------

_NUMBER_AT_END = re.compile(
    r"^(?P<street>.*?\S)\s+(?P<number>\d+(?:\s?[A-Za-z])?(?:\s*[-–/]\s*\d+(?:\s?[A-Za-z])?)?)\s*$"
)
_RANGE = re.compile(r"^\s*(\d+)\s*[-–]\s*(\d+)\s*$")
#: 5a-5c, 5a-c: the lettered houses of one number
_LETTER_RANGE = re.compile(r"^\s*(\d+)\s?([a-zA-Z])\s*[-–]\s*(?:(\d+)\s?)?([a-zA-Z])\s*$")
#: a house name that is only a number (or numbers): no address on its own
_ONLY_NUMBER = re.compile(r"^[\d\s,;/\-–]*\d[\d\s,;/\-–]*[a-zA-Z]?$")
#: Abbreviations of street words and their long forms (issue 18), on the folded, accent-free name.
#: "st" is Saint at the start of a name (St. Pauli, St-Roman) and Street at its end (King St).
_ABBREVIATIONS_START = {"st": "saint", "ste": "sainte", "av": "avenue", "ave": "avenue", "bd": "boulevard",
                        "bld": "boulevard", "pl": "place"}  # fmt: skip
_ABBREVIATIONS_END = {"st": "street", "rd": "road", "av": "avenue", "ave": "avenue", "pl": "platz", "sq": "square",
                      "dr": "drive", "ln": "lane"}  # fmt: skip
_ABBREVIATIONS_ANY = {"str": "strasse", "bd": "boulevard", "bvd": "boulevard", "av": "avenue"}
_TRANSLIT = {"ä": "ae", "ö": "oe", "ü": "ue"}


def split_address(text: str) -> tuple[str, str | None]:
    """``"Berliner Tor 5-21"`` → ``("Berliner Tor", "5-21")``; no trailing number → ``(text, None)``."""
    match = _NUMBER_AT_END.match(text.strip())
    if match is None:
        return text.strip(), None
    return match.group("street"), match.group("number")


def _street_key(text: str) -> str:
    folded = unicodedata.normalize("NFKC", text).casefold()  # casefold turns ß into ss
    folded = "".join(_TRANSLIT.get(c, c) for c in folded)
    folded = "".join(c for c in unicodedata.normalize("NFKD", folded) if not unicodedata.combining(c))
    folded = re.sub(r"(\w)pl\.(?=\s|$)", r"\1platz", folded)  # Karlspl. → Karlsplatz
    folded = _expand_abbreviations(folded)
    # "Str." / "str" at the end of a word is short for "straße" (already folded to "strasse")
    folded = re.sub(r"str\b\.?", "strasse", folded)
    return re.sub(r"[^0-9a-z]", "", folded)


def _expand_abbreviations(folded: str) -> str:
    """Long forms of abbreviated street words (St./Saint/Street, Av./Avenue, Pl./Platz …) in a
    case-folded, accent-free street name, so that both spellings give the same lookup key."""
    words = [w for w in re.split(r"[\s.\-']+", folded) if w]
    if not words:
        return folded
    out = []
    for i, word in enumerate(words):
        if i == 0 and len(words) > 1 and word in _ABBREVIATIONS_START:
            out.append(_ABBREVIATIONS_START[word])
        elif i == len(words) - 1 and len(words) > 1 and word in _ABBREVIATIONS_END:
            out.append(_ABBREVIATIONS_END[word])
        else:
            out.append(_ABBREVIATIONS_ANY.get(word, word))
    return " ".join(out)


def _number_key(number: str) -> str:
    return re.sub(r"\s+", "", number.casefold()).replace("–", "-")


def address_key(text: str) -> str:
    """The loose form of an address used for lookup: ``"Stiftstr. 69"`` → ``"stiftstrasse|69"``."""
    street, number = split_address(text)
    return f"{_street_key(street)}|{_number_key(number) if number else ''}"


def expand_housenumber(value: str, *, max_span: int = 200) -> tuple[list[str], list[str]]:
    """The house numbers an ``addr:housenumber`` stands for.

    Returns
    -------
    (explicit, expanded)
        ``explicit``: the numbers as written (``"37,39"`` → ``["37", "39"]``, ``"5-21"`` → ``["5-21"]``);
        ``expanded``: the numbers inside ranges (``"5-21"`` → ``["5", "7", …, "21"]``, every second
        number when both ends have the same parity).
    """
    explicit: list[str] = []
    expanded: list[str] = []
    for part in re.split(r"[;,]", value):
        part = part.strip()
        if not part:
            continue
        explicit.append(part)
        match = _RANGE.match(part)
        if match:
            low, high = int(match.group(1)), int(match.group(2))
            if low < high and high - low <= max_span:
                step = 2 if (high - low) % 2 == 0 else 1
                expanded.extend(str(n) for n in range(low, high + 1, step))
            continue
        expanded.extend(_lettered_houses(part))
    return explicit, expanded


def _lettered_houses(part: str) -> list[str]:
    """``5a-5c`` (or ``5a-c``) → ``5a``, ``5b``, ``5c``; anything else → nothing."""
    match = _LETTER_RANGE.match(part)
    if match is None or (match.group(3) is not None and match.group(3) != match.group(1)):
        return []
    first, last = match.group(2).lower(), match.group(4).lower()
    if not first < last:
        return []
    return [f"{match.group(1)}{chr(c)}" for c in range(ord(first), ord(last) + 1)]


def _natural_key(text: str) -> tuple[Any, ...]:
    street, number = split_address(text)
    digits = re.match(r"\d+", number or "")
    return (_street_key(street), int(digits.group()) if digits else -1, number or "", text)


# -- resolution ---------------------------------------------------------------------------------


@dataclass(slots=True)
class _Carrier:
    kind: str  # "node" | "entrance" | "way" | "relation"
    element: Node | Way | Relation
    geometry: BaseGeometry  # in the local frame
    entrances: list[int]


def _way_geometry(way: Way, xy: Mapping[int, tuple[float, float]]) -> BaseGeometry | None:
    import shapely
    from shapely.geometry import LineString, Point, Polygon

    coords = [xy[ref] for ref in way.nodes if ref in xy]
    if not coords:
        return None
    if way.is_closed and len(coords) >= 4 and coords[0] == coords[-1]:
        polygon = Polygon(coords)
        return polygon if polygon.is_valid else shapely.make_valid(polygon)
    if len(coords) >= 2:
        return LineString(coords)
    return Point(coords[0])


def _relation_geometry(rel: Relation, data: OsmData, xy: Mapping[int, tuple[float, float]]) -> BaseGeometry | None:
    import shapely
    from shapely.geometry import LineString, MultiPoint
    from shapely.ops import polygonize, unary_union

    lines = []
    points = []
    for member in rel.members:
        if member.type != "way" or member.role not in ("outer", "outline", ""):
            continue
        way = data.ways.get(member.ref)
        if way is None:
            continue
        coords = [xy[ref] for ref in way.nodes if ref in xy]
        points.extend(coords)
        if len(coords) >= 2:
            lines.append(LineString(coords))
    if not points:
        return None
    polygons = list(polygonize(unary_union(lines))) if lines else []
    if polygons:
        merged = unary_union(polygons)
        return merged if merged.is_valid else shapely.make_valid(merged)
    # Members cut by the area's border: no closed ring; the outline's points still say where it is.
    return MultiPoint(points).convex_hull


def _outline(geometry: BaseGeometry) -> BaseGeometry:
    """A polygon's outline (its edge, where the doors are); other geometries as they are."""
    if geometry.geom_type in ("Polygon", "MultiPolygon"):
        return geometry.boundary
    return geometry


def _outline_nodes(element: Way | Relation, data: OsmData) -> list[int]:
    if isinstance(element, Way):
        return list(element.nodes)
    refs: list[int] = []
    for member in element.members:
        if member.type == "way" and member.role in ("outer", "outline", ""):
            way = data.ways.get(member.ref)
            if way is not None:
                refs.extend(way.nodes)
    return refs


def _street_of(tags: Mapping[str, str]) -> str | None:
    street = (tags.get("addr:street") or tags.get("addr:place") or "").strip()
    return street or None


def _address_texts(tags: Mapping[str, str], max_span: int) -> list[tuple[str, str | None, str | None, str | None]]:
    """(address, housenumber, housename, range) for a carrier's tags."""
    street = _street_of(tags)
    out: list[tuple[str, str | None, str | None, str | None]] = []
    number = (tags.get("addr:housenumber") or "").strip()
    name = (tags.get("addr:housename") or "").strip()
    if number and street:
        explicit, expanded = expand_housenumber(number, max_span=max_span)
        for part in explicit:
            out.append((f"{street} {part}", part, name or None, None))
        ranges = [p for p in explicit if _RANGE.match(p)]
        for part in expanded:
            if part not in explicit:
                out.append((f"{street} {part}", part, name or None, ranges[0] if len(ranges) == 1 else number))
    if name and (street or not _ONLY_NUMBER.match(name)):
        # a name that is only a number is no address without its street ("12" alone finds nothing)
        out.append((f"{street} {name}" if street else name, number or None, name, None))
    return out


def _is_entrance(tags: Mapping[str, str], options: AddressOptions) -> bool:
    value = tags.get("entrance") or tags.get("door")
    if value is None and "addr:door" in tags:
        value = "yes"
    if value is None and tags.get("railway") == "subway_entrance":
        value = "yes"
    return (
        value is not None
        and value not in options.entrance_exclude
        and tags.get("entrance") not in options.entrance_exclude
    )


#: Tags that make a named element a destination of its own (a named place), in the order
#: their value is used as the place's kind.
#: Values of those keys that are street furniture or parking, not somewhere a user walks to.
_NOT_A_PLACE = frozenset(
    {
        "parking", "parking_entrance", "parking_space", "bicycle_parking", "motorcycle_parking", "bench",
        "waste_basket", "waste_disposal", "vending_machine", "car_sharing", "recycling", "telephone",
        "post_box", "fountain", "shelter", "charging_station", "bicycle_rental", "grit_bin", "clock",
        "picnic_table", "playground", "pitch", "garden", "track", "artwork", "information", "viewpoint",
    }
)  # fmt: skip
_PLACE_BUILDINGS = frozenset(
    {"university", "school", "college", "hospital", "train_station", "church", "hotel", "public", "civic",
     "government", "office", "retail", "supermarket", "kindergarten", "museum", "library"}
)  # fmt: skip
_STATION_PREFIX = re.compile(
    r"^\s*(?:u-?bahn(?:hof|station)?|s-?bahn(?:hof|station)?|u-?bf\.?|s-?bf\.?|bahnhof|bf\.?|haltestelle|station|u|s)"
    r"(?:\s+|-(?=\w))",
    re.IGNORECASE,
)


def strip_station_prefix(name: str) -> str:
    """``"U Lohmühlenstraße"`` → ``"Lohmühlenstraße"`` (also ``S``, ``U-Bahn``, ``Bahnhof``, …)."""
    stripped = _STATION_PREFIX.sub("", name, count=1).strip()
    return stripped or name.strip()


def place_kind(tags: Mapping[str, str]) -> str | None:
    """What a named element is as a destination (``"station"``, ``"bank"``, …), None: no place."""
    if not (tags.get("name") or "").strip() or "highway" in tags:
        return None
    if tags.get("railway") in STATION_RAILWAY or tags.get("public_transport") in STATION_PUBLIC_TRANSPORT:
        return "station"
    for key in PLACE_KEYS:
        value = tags.get(key)
        if value and value not in _NOT_A_PLACE and value != "no":
            return value
    building = tags.get("building")
    if building in _PLACE_BUILDINGS:
        return building
    return None


def with_associated_streets(data: OsmData) -> OsmData:
    """The data with ``addr:street`` given to the houses of ``type=associatedStreet`` relations
    (role ``house``) that have neither ``addr:street`` nor ``addr:place``: the relation's ``name``
    (or that of its ``street`` member). ``data`` is not modified; without such houses it is returned."""
    streets: dict[tuple[str, int], str] = {}
    for rel in data.relations.values():
        if rel.tags.get("type") != "associatedStreet":
            continue
        name = (rel.tags.get("name") or "").strip()
        if not name:
            street_ways = [data.ways.get(m.ref) for m in rel.members if m.type == "way" and m.role == "street"]
            name = next(
                ((w.tags.get("name") or "").strip() for w in street_ways if w is not None and w.tags.get("name")), ""
            )
        if not name:
            continue
        for member in rel.members:
            if member.role == "house":
                streets.setdefault((member.type, member.ref), name)
    changes: dict[tuple[str, int], str] = {}
    for (kind, ref), name in streets.items():
        element = data.get(kind, ref)  # type: ignore[arg-type]
        if element is not None and not _street_of(element.tags):
            changes[(kind, ref)] = name
    if not changes:
        return data
    out = OsmData(header=data.header)
    out.nodes, out.ways, out.relations = dict(data.nodes), dict(data.ways), dict(data.relations)
    for (kind, ref), name in changes.items():
        tables: dict[str, dict[int, Any]] = {"node": out.nodes, "way": out.ways, "relation": out.relations}
        table = tables[kind]
        element = table[ref]
        table[ref] = replace(element, tags={**element.tags, "addr:street": name})
    return out


def walkable_way_ids(data: OsmData) -> set[int]:
    """Ways an augmented file marks walkable: ``highway`` in the SPEC list and no ``sgd:walkable=no``,
    and roads walked on their sidewalks (``sgd:walkable=sidewalk``; mesh moves their addresses onto
    the sidewalk on the address's side)."""
    return {
        w.id
        for w in data.ways.values()
        if (w.tags.get("highway") in ALLOWED_HIGHWAY and w.tags.get("sgd:walkable") != "no")
        or w.tags.get("sgd:walkable") == "sidewalk"
    }


def _is_obstacle(node: Node | None) -> bool:
    """A node a route cannot end on: an obstacle on the centreline (``barrier=bollard|lift_gate|
    tree`` after augment; the lanes pass it, the centreline node itself is impassable)."""
    return node is not None and node.tags.get("barrier") in ALLOWED_BARRIER


class _Network:
    """Routable nodes, the ones fit for snapping, and spatial indexes over them and their ways.

    Also the connected parts of the walkable ways (nodes shared between ways) and the car roads
    that are not walked: an address whose nodes all lie on a small part cut off from the rest
    (a pedestrian area mapped beside a street but not joined to it) may also use the nearest node
    of the largest part — unless the way there crosses such a road (:meth:`main_nearest`)."""

    def __init__(
        self, data: OsmData, walkable: Collection[int], xy: Mapping[int, tuple[float, float]], options: AddressOptions
    ) -> None:
        from shapely import STRtree
        from shapely.geometry import LineString, Point

        self.routable: set[int] = set()
        snappable: set[int] = set()
        lines = []
        lines_refs: list[tuple[LineString, list[int]]] = []
        parent: dict[int, int] = {}

        def find(a: int) -> int:
            while parent.setdefault(a, a) != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            return a

        for way_id in sorted(walkable):
            way = data.ways.get(way_id)
            if way is None:
                continue
            refs = [ref for ref in way.nodes if ref in xy]
            self.routable.update(refs)
            for a, b in itertools.pairwise(refs):
                parent[find(a)] = find(b)
            if not any_condition_holds(options.snap_exclude, way.tags):
                snappable.update(r for r in refs if not _is_obstacle(data.nodes.get(r)))
                if len(refs) >= 2:
                    lines.append(LineString([xy[r] for r in refs]))
                    ends = [r for r in refs if not _is_obstacle(data.nodes.get(r))]
                    if ends:
                        lines_refs.append((lines[-1], ends))
        self.xy = xy
        self.ids = sorted(snappable)
        self.points = [Point(xy[i]) for i in self.ids]
        self.tree = STRtree(self.points) if self.points else None
        self.lines = lines
        self.line_tree = STRtree(lines) if lines else None
        self.obstacles = {r for r in self.routable if _is_obstacle(data.nodes.get(r))}
        roots = [find(r) for r in self.ids]
        sizes: dict[int, int] = {}
        for root in roots:
            sizes[root] = sizes.get(root, 0) + 1
        self.main_root = max(sizes, key=lambda r: (sizes[r], -r)) if sizes else None
        self.part = {r: find(r) for r in self.routable}
        self.main_lines = [(line, refs) for line, refs in lines_refs if find(refs[0]) == self.main_root]
        self.main_tree = STRtree([line for line, _ in self.main_lines]) if self.main_lines else None
        roads = [
            LineString([xy[r] for r in refs])
            for w in data.ways.values()
            if "sgd:road:width" in w.tags
            and w.tags.get("sgd:walkable") in ("no", "sidewalk")
            and not any(k in w.tags for k in ("bridge", "tunnel"))
            and len(refs := [r for r in w.nodes if r in xy]) >= 2
        ]
        self.road_tree = STRtree(roads) if roads else None
        self.roads = roads

    def in_main_part(self, node_id: int) -> bool:
        return self.part.get(node_id) == self.main_root

    def main_nearest(self, x: float, y: float) -> tuple[int, float, tuple[float, float]] | None:
        """The way of the largest part nearest to (x, y): its node nearest to the foot of the
        perpendicular, the distance to the way and the foot (where the router ends the route) —
        None when there is none or the straight way there crosses a car road that is not walked."""
        from shapely.geometry import LineString, Point

        if self.main_tree is None:
            return None
        here = Point(x, y)
        index, distance = self.main_tree.query_nearest(here, return_distance=True)
        line, refs = self.main_lines[int(index[0])]
        foot = line.interpolate(line.project(here))
        node = min(refs, key=lambda r: (foot.distance(Point(self.xy[r])), r))
        if self.road_tree is not None:
            reach = LineString([(x, y), (foot.x, foot.y)])
            for hit in self.road_tree.query(reach, predicate="intersects").tolist():
                if self.roads[hit].distance(foot) > 0.5:  # not the road the way ends on
                    return None
        return node, float(distance[0]), (float(foot.x), float(foot.y))

    def nearest(self, geometry: BaseGeometry) -> tuple[int, float] | None:
        """The snappable node nearest to a geometry (ties: the smallest id) and its distance."""
        if self.tree is None:
            return None
        indices, distances = self.tree.query_nearest(geometry, return_distance=True, all_matches=True)
        best = min(zip(distances.tolist(), (self.ids[i] for i in indices.tolist()), strict=True))
        return best[1], best[0]

    def path_distance(self, x: float, y: float) -> float:
        """Metres from a point to the nearest walkable (snappable) way."""
        from shapely.geometry import Point

        if self.line_tree is None:
            return math.inf
        _, distances = self.line_tree.query_nearest(Point(x, y), return_distance=True)
        return float(distances.min()) if len(distances) else math.inf

    def join(self, node_id: int) -> tuple[int, float] | None:
        """A node itself when it is routable, else the snappable node nearest to it."""
        from shapely.geometry import Point

        if node_id in self.routable and node_id not in self.obstacles:
            return node_id, 0.0
        return self.nearest(Point(self.xy[node_id]))


def _facade_door(geometry: BaseGeometry, network: _Network) -> tuple[float, float] | None:
    """The middle of the outline's side that faces a path: the side whose midpoint is nearest a
    walkable way (sides shorter than 1.5 m, the corners' stubs, only when there is nothing else).
    Never a corner of the outline — where no door is mapped, a door is somewhere along a wall."""
    polygons = list(getattr(geometry, "geoms", [geometry]))
    best: tuple[float, float, tuple[float, float]] | None = None
    for polygon in polygons:
        if polygon.geom_type != "Polygon":
            continue
        coords = list(polygon.exterior.coords)
        for (ax, ay), (bx, by) in itertools.pairwise(coords):
            length = math.hypot(bx - ax, by - ay)
            if length <= 0.0:
                continue
            mx, my = (ax + bx) / 2.0, (ay + by) / 2.0
            # short sides rank behind every side of a usable length
            rank = network.path_distance(mx, my) + (1000.0 if length < 1.5 else 0.0)
            if best is None or (rank, -length) < (best[0], best[1]):
                best = (rank, -length, (mx, my))
    return best[2] if best is not None else None


def _collect_carriers(
    data: OsmData, xy: Mapping[int, tuple[float, float]], options: AddressOptions
) -> tuple[list[_Carrier], list[_Carrier]]:
    """(address and place carriers, every building — for address nodes and POIs inside them)."""
    from shapely.geometry import Point

    nodes = data.nodes
    carriers: list[_Carrier] = []
    buildings: list[_Carrier] = []
    areas: list[Way | Relation] = [*data.ways.values(), *data.relations.values()]
    for area in areas:
        tags = area.tags
        if isinstance(area, Relation) and tags.get("type") not in ("multipolygon", "building"):
            continue
        has_address = "addr:housenumber" in tags or "addr:housename" in tags
        is_place = place_kind(tags) is not None
        if not has_address and not is_place and "building" not in tags:
            continue
        geometry = _way_geometry(area, xy) if isinstance(area, Way) else _relation_geometry(area, data, xy)
        if geometry is None:
            continue
        own_keys = {address_key(a) for a, *_ in _address_texts(tags, options.max_range_span)}
        entrances = []
        for ref in dict.fromkeys(_outline_nodes(area, data)):
            node = nodes.get(ref)
            if node is None or not _is_entrance(node.tags, options):
                continue
            node_keys = {address_key(a) for a, *_ in _address_texts(node.tags, options.max_range_span)}
            # an entrance with another address of its own belongs to that address
            if node_keys and not own_keys & node_keys:
                continue
            entrances.append(ref)
        carrier = _Carrier("way" if isinstance(area, Way) else "relation", area, geometry, entrances)
        if "building" in tags and geometry.geom_type in ("Polygon", "MultiPolygon"):
            buildings.append(carrier)
        if has_address or is_place:
            carriers.append(carrier)
    for node in nodes.values():
        if "addr:housenumber" in node.tags or "addr:housename" in node.tags or place_kind(node.tags) is not None:
            kind = "entrance" if _is_entrance(node.tags, options) else "node"
            carriers.append(_Carrier(kind, node, Point(xy[node.id]), []))
    return carriers, buildings


def _carrier_nodes(
    carrier: _Carrier,
    entrances: Sequence[int],
    network: _Network,
    data: OsmData,
    options: AddressOptions,
    outline: BaseGeometry | None,
) -> tuple[dict[int, tuple[float, tuple[float, float]]], float | None]:
    """The routable nodes of a carrier → (distance, door x/y), best first, and the nearest one too far.

    ``outline``: the building whose facade stands in for a door when no entrance is mapped
    (the carrier's own polygon, or the building an address node lies in)."""
    from shapely.geometry import Point

    found: list[tuple[int, float, int, tuple[float, float]]] = []  # (rank, distance, node, door)
    best_far: float | None = None

    def consider(joined: tuple[int, float] | None, rank: int, door: tuple[float, float]) -> None:
        nonlocal best_far
        if joined is None:
            return
        if joined[1] <= options.max_distance_m:
            found.append((rank, joined[1], joined[0], door))
        else:
            best_far = joined[1] if best_far is None else min(best_far, joined[1])

    for ref in entrances:
        consider(network.join(ref), 0 if data.nodes[ref].tags.get("entrance") == "main" else 1, network.xy[ref])
    if not found:
        element = carrier.element
        door = _facade_door(outline, network) if outline is not None else None
        if door is not None:
            # the route ends on the way in front of the door (the router splits its edge), so
            # the limit is the door's distance to that way; the node is the edge's anchor
            nearest = network.nearest(Point(door))
            consider(None if nearest is None else (nearest[0], network.path_distance(*door)), 2, door)
        elif isinstance(element, Node):
            consider(network.join(element.id), 2, network.xy[element.id])
        else:
            consider(network.nearest(_outline(carrier.geometry)), 2, carrier.geometry.centroid.coords[0])
    if found and not any(network.in_main_part(node) for _, _, node, _ in found):
        # cut off from the rest (a mapping defect sgd validate reports): the nearest node of the
        # largest part too, if it is within reach and no road lies between
        _, _, _, door = min(found)
        reached = network.main_nearest(*door)
        if reached is not None:
            # the route ends on that way, at its point nearest to the door (the router looks for
            # the way in front of an entry's door: the cut-off piece would be nearer)
            consider((reached[0], reached[1]), 3, reached[2])
    found.sort()
    chosen: dict[int, tuple[float, tuple[float, float]]] = {}
    for _, distance, node_id, door in found:
        chosen.setdefault(node_id, (round(distance, 2), door))
    return chosen, best_far


def _place_texts(
    tags: Mapping[str, str], station_names: Mapping[str, str]
) -> list[tuple[str, str | None, str | None, str | None]]:
    """The named place of a carrier as an address text (``"Sparda-Bank"``, ``"U Lohmühlenstraße"``)."""
    kind = place_kind(tags)
    if kind is None:
        return []
    name = tags["name"].strip()
    if kind == "station":
        name = station_names.get(_street_key(strip_station_prefix(name)), name)
    return [(name, None, None, None)]


def _station_names(data: OsmData) -> dict[str, str]:
    """Loose station name → how a user says it: the ``U …``/``S …`` form where the map has one."""
    names: dict[str, str] = {}
    elements: list[Node | Way | Relation] = [*data.nodes.values(), *data.ways.values(), *data.relations.values()]
    for element in elements:
        if place_kind(element.tags) != "station":
            continue
        name = element.tags["name"].strip()
        key = _street_key(strip_station_prefix(name))
        if name != strip_station_prefix(name) or key not in names:
            names[key] = name
    return names


def addresses_from_osm(
    data: OsmData,
    *,
    walkable: Collection[int] | None = None,
    options: AddressOptions | None = None,
) -> AddressResolution:
    """Find the routable nodes for every address and named place in the data (see the module docstring).

    Parameters
    ----------
    data
        OSM data holding address carriers and the walkable network (e.g. an augmented file).
    walkable
        Ids of the walkable ways; by default those with a SPEC ``highway`` and without
        ``sgd:walkable=no``.
    options
        Distance limit, entrance and snapping rules.

    Returns
    -------
    AddressResolution
        The entries (sorted by street, then house number), and what could not be placed.
    """
    from shapely import STRtree

    options = options if options is not None else AddressOptions()
    walkable = walkable_way_ids(data) if walkable is None else walkable
    data = with_associated_streets(data)
    if not data.nodes:
        return AddressResolution(entries=())
    nodes = data.nodes
    frame = LocalFrame.around([n.lat for n in nodes.values()], [n.lon for n in nodes.values()])
    ids = list(nodes)
    xs, ys = frame.to_xy([nodes[i].lat for i in ids], [nodes[i].lon for i in ids])
    xy = {i: (float(x), float(y)) for i, x, y in zip(ids, xs.tolist(), ys.tolist(), strict=True)}
    network = _Network(data, walkable, xy, options)
    stations = _station_names(data)
    # a station's stops and platforms lead to its entrances when it has any
    stations_with_entrances = {
        _street_key(strip_station_prefix(n.tags["name"]))
        for n in nodes.values()
        if n.tags.get("railway") == "subway_entrance" and (n.tags.get("name") or "").strip()
    }

    carriers, buildings = _collect_carriers(data, xy, options)
    building_tree = STRtree([b.geometry for b in buildings]) if buildings else None

    entries: list[AddressEntry] = []
    too_far: list[AddressProblem] = []
    incomplete: list[str] = []
    for carrier in carriers:
        element = carrier.element
        source = f"{element.type}/{element.id}"
        addresses = _address_texts(element.tags, options.max_range_span)
        kind = place_kind(element.tags)
        places = _place_texts(element.tags, stations)
        if (
            kind == "station"
            and element.tags.get("railway") != "subway_entrance"
            and _street_key(strip_station_prefix(element.tags["name"])) in stations_with_entrances
        ):
            places = []  # reached through its entrances (their own entries, under the same name)
        if not addresses and not places:
            if kind is None:
                incomplete.append(source)
            continue
        entrances = carrier.entrances
        outline: BaseGeometry | None = (
            carrier.geometry if carrier.geometry.geom_type in ("Polygon", "MultiPolygon") else None
        )
        if carrier.kind == "node" and building_tree is not None:
            hits = sorted(building_tree.query(carrier.geometry, predicate="intersects").tolist())
            if hits:
                with_doors = [h for h in hits if buildings[h].entrances]
                entrances = buildings[with_doors[0]].entrances if with_doors else []
                outline = buildings[hits[0]].geometry
        elif carrier.kind == "entrance":
            entrances = [element.id]
        chosen, best_far = _carrier_nodes(carrier, entrances, network, data, options, outline)
        if isinstance(element, Node):
            lat, lon = element.lat, element.lon
        else:
            centre = carrier.geometry.centroid
            clat, clon = frame.to_latlon(centre.x, centre.y)
            lat, lon = float(clat), float(clon)
        doors = []
        for _, (dx, dy) in chosen.values():
            dlat, dlon = frame.to_latlon(dx, dy)
            doors.append((round(float(dlat), 7), round(float(dlon), 7)))
        texts = [(t, "address") for t in addresses] + [(t, kind or "place") for t in places]
        for (address, number, name, range_), what in texts:
            if not chosen:
                too_far.append(AddressProblem(address, source, None if best_far is None else round(best_far, 2)))
                continue
            entries.append(
                AddressEntry(
                    address=address,
                    street=_street_of(element.tags) if what == "address" else None,
                    housenumber=number,
                    housename=name,
                    nodes=tuple(chosen),
                    lat=round(lat, 7),
                    lon=round(lon, 7),
                    source=source,
                    distance_m=next(iter(chosen.values()))[0],
                    distances_m=tuple(d for d, _ in chosen.values()),
                    range=range_,
                    kind=what,
                    doors=tuple(doors),
                )
            )
    # A number with a carrier of its own does not also come from a range.
    specific = {address_key(e.address) for e in entries if e.range is None}
    kept = []
    expanded = 0
    for entry in entries:
        if entry.range is not None:
            if address_key(entry.address) in specific:
                continue
            expanded += 1
        kept.append(entry)
    kept.sort(key=lambda e: (_natural_key(e.address), e.source or ""))
    problems = sorted(set(too_far), key=lambda p: (_natural_key(p.address), p.source))
    # an address is reported only when none of its carriers got a node
    placed = {address_key(e.address) for e in kept}
    problems = [p for p in problems if address_key(p.address) not in placed]
    for problem in problems:
        log.warning(
            "address %s (%s): no routable node within %g m (nearest %s)",
            problem.address,
            problem.source,
            options.max_distance_m,
            "none" if problem.distance_m is None else f"{problem.distance_m:g} m",
        )
    return AddressResolution(
        entries=tuple(kept), too_far=tuple(problems), incomplete=tuple(sorted(incomplete)), expanded=expanded
    )


# -- files ----------------------------------------------------------------------------------------


def format_adr(entries: Iterable[AddressEntry]) -> str:
    """The thesis's text format: ``# Address list`` and one ``Address : node_id`` line per node.

    Where known, the line goes on with the door that node serves and the kind of a named
    place: ``Sparda-Bank : 313339524 door=53.5541,10.0228 kind=bank`` (readers of the thesis's
    format stop at the node id; :func:`parse_adr` reads both).
    """
    lines = ["# Address list"]
    for entry in entries:
        kind = f" kind={entry.kind}" if entry.kind != "address" else ""
        if entry.nodes:
            for i, node in enumerate(entry.nodes):
                door = f" door={entry.doors[i][0]!r},{entry.doors[i][1]!r}" if i < len(entry.doors) else ""
                lines.append(f"{entry.address} : {node}{door}{kind}")
        elif entry.lat is not None and entry.lon is not None:
            lines.append(f"{entry.address} : {entry.lat!r},{entry.lon!r}{kind}")
    return "\n".join(lines) + "\n"


def address_list_json(entries: Iterable[AddressEntry]) -> dict[str, Any]:
    """The JSON document of docs/tags.md: ``{"addresses": [...]}``."""
    return {"addresses": [e.to_json() for e in entries]}


def _format_of(target: PathLike | None, format: AddressFormat | None) -> AddressFormat:
    if format is not None:
        if format not in ("adr", "json"):
            raise ParameterError(f"format: {format!r} is not one of adr, json")
        return format
    name = str(target or "").lower()
    return "json" if name.endswith(".json") else "adr"


def write_address_list(
    entries: Iterable[AddressEntry], target: PathLike | None, *, format: AddressFormat | None = None
) -> None:
    """Write an address list atomically (``.json`` → JSON, anything else → ``.adr`` text)."""
    fmt = _format_of(target, format)
    entries = list(entries)
    if fmt == "json":
        text = json.dumps(address_list_json(entries), indent=2, ensure_ascii=False, allow_nan=False) + "\n"
    else:
        text = format_adr(entries)
    with atomic_output(target) as out:
        out.write(text.encode("utf-8"))


_ADR_LATLON = re.compile(r"^\s*([-+]?\d+(?:\.\d+)?)\s*,\s*([-+]?\d+(?:\.\d+)?)\s*$")


def _adr_latlon(value: str, where: str) -> tuple[float, float] | None:
    match = _ADR_LATLON.match(value)
    if match is None:
        return None
    lat, lon = float(match.group(1)), float(match.group(2))
    if not (abs(lat) <= 90 and abs(lon) <= 180):
        raise InputError(f"{where}: {lat},{lon} is not a valid lat,lon")
    return lat, lon


def parse_adr(text: str, *, source: str = "<adr>") -> list[AddressEntry]:
    """Read the ``.adr`` text format (node ids, or the thesis program's ``lat,lon``).

    Lines of one address are merged into one entry (several nodes); ``#`` starts a comment.
    After the node id a line may give ``door=lat,lon`` (the door that node serves) and
    ``kind=…`` (what a named place is); files without them (the thesis's) read as before.

    Raises
    ------
    InputError
        A line that is not ``address : node_id`` or ``address : lat,lon``; names file and line.
    """
    by_address: dict[str, dict[str, Any]] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        where = f"{source}:{number}"
        if ":" not in line:
            raise InputError(f"{where}: expected 'address : node_id', got {raw.strip()!r}")
        address, value = (part.strip() for part in line.rsplit(":", 1))
        if not address:
            raise InputError(f"{where}: the address is empty")
        first, *extras = value.split() or [""]
        record = by_address.setdefault(address, {"nodes": [], "positions": [], "doors": [], "kind": "address"})
        door: tuple[float, float] | None = None
        for extra in extras:
            key, _, item = extra.partition("=")
            if key == "kind" and re.fullmatch(r"[\w:-]+", item):
                record["kind"] = item
            elif key == "door" and (door := _adr_latlon(item, where)) is not None:
                pass
            else:
                raise InputError(f"{where}: {extra!r} is not door=lat,lon or kind=…")
        if re.fullmatch(r"[-+]?\d+", first):
            record["nodes"].append(int(first))
            record["doors"].append(door)
            continue
        position = _adr_latlon(first, where)
        if position is None:
            raise InputError(f"{where}: {first!r} is neither a node id nor lat,lon")
        record["positions"].append(position)
    entries: list[AddressEntry] = []
    for address, record in by_address.items():
        street_: str | None
        street_, number_ = split_address(address)
        kind = record["kind"]
        if kind != "address":
            street_, number_ = None, None
        nodes = tuple(dict.fromkeys(record["nodes"]))
        positions = record["positions"] or [(None, None)]
        if nodes:
            lat, lon = positions[0]
            first_door = {n: d for n, d in zip(record["nodes"], record["doors"], strict=True) if d is not None}
            doors = tuple(first_door[n] for n in nodes) if len(first_door) == len(nodes) else ()
            entries.append(AddressEntry(address, street_, number_, None, nodes, lat, lon, kind=kind, doors=doors))
        else:
            # the thesis variant: one entry per position (an address may have several doors)
            entries.extend(
                AddressEntry(address, street_, number_, None, (), lat, lon, kind=kind) for lat, lon in positions
            )
    return entries


def _json_node_ids(value: Any, where: str) -> tuple[int, ...]:
    if not isinstance(value, list):
        raise InputError(f"{where}: 'nodes' must be a list of node ids")
    out = []
    for item in value:
        if isinstance(item, bool) or not isinstance(item, (int, str)):
            raise InputError(f"{where}: node id {item!r} is not an integer")
        try:
            out.append(int(item))
        except ValueError:
            raise InputError(f"{where}: node id {item!r} is not an integer") from None
    return tuple(out)


def _json_optional_float(obj: Mapping[str, Any], key: str, where: str) -> float | None:
    value = obj.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{where}: {key!r} must be a finite number, got {value!r}")
    return float(value)


def _json_optional_str(obj: Mapping[str, Any], key: str, where: str) -> str | None:
    value = obj.get(key)
    if value is None or isinstance(value, str):
        return value
    raise InputError(f"{where}: {key!r} must be a string, got {value!r}")


def _json_doors(value: Any, where: str) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, list):
        raise InputError(f"{where}: 'doors' must be a list of [lat, lon]")
    doors = []
    for item in value:
        if (
            not isinstance(item, list)
            or len(item) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in item)
            or abs(item[0]) > 90
            or abs(item[1]) > 180
        ):
            raise InputError(f"{where}: door {item!r} is not [lat, lon]")
        doors.append((float(item[0]), float(item[1])))
    return tuple(doors)


def parse_address_json(obj: Any, *, source: str = "<json>") -> list[AddressEntry]:
    """Read ``{"addresses": [...]}`` (docs/tags.md) or the prototype's ``{"addresslist": [...]}``."""
    if not isinstance(obj, dict) or not ({"addresses", "addresslist"} & set(obj)):
        raise InputError(f"{source}: expected a JSON object with 'addresses' (or the prototype's 'addresslist')")
    items = obj.get("addresses", obj.get("addresslist"))
    if not isinstance(items, list):
        raise InputError(f"{source}: 'addresses' must be a list")
    entries = []
    for index, item in enumerate(items):
        where = f"{source}: address [{index}]"
        if not isinstance(item, dict):
            raise InputError(f"{where}: expected an object")
        address = item.get("address")
        if not isinstance(address, str) or not address.strip():
            raise InputError(f"{where}: 'address' must be a non-empty string")
        street, number = split_address(address)
        lat = _json_optional_float(item, "lat", where)
        lon = _json_optional_float(item, "lon", where)
        if (lat is not None and not abs(lat) <= 90) or (lon is not None and not abs(lon) <= 180):
            raise InputError(f"{where}: lat/lon out of range")
        distances = item.get("distances_m") or []
        if not isinstance(distances, list):
            raise InputError(f"{where}: 'distances_m' must be a list")
        entries.append(
            AddressEntry(
                address=address.strip(),
                street=_json_optional_str(item, "street", where)
                or (street if item.get("kind", "address") == "address" else None),
                housenumber=_json_optional_str(item, "housenumber", where)
                or (number if item.get("kind", "address") == "address" else None),
                housename=_json_optional_str(item, "housename", where),
                nodes=_json_node_ids(item.get("nodes", []), where),
                lat=lat,
                lon=lon,
                source=_json_optional_str(item, "source", where),
                distance_m=_json_optional_float(item, "distance_m", where),
                distances_m=tuple(_json_optional_float({"d": d}, "d", where) or 0.0 for d in distances),
                range=_json_optional_str(item, "range", where),
                kind=_json_optional_str(item, "kind", where) or "address",
                doors=_json_doors(item.get("doors") or [], where),
            )
        )
    return entries


def read_address_list(path: PathLike) -> list[AddressEntry]:
    """Read an address list file: JSON (either layout) or ``.adr`` text (node ids or ``lat,lon``)."""
    from pathlib import Path

    file = Path(path)
    if not file.is_file():
        raise NotFoundError(f"{file}: no such file")
    try:
        text = file.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{file}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    if text.lstrip().startswith(("{", "[")):
        try:
            obj = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"{file}: not valid JSON: {exc}") from None
        return parse_address_json(obj, source=str(file))
    return parse_adr(text, source=str(file))


# -- lookup ---------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class AddressMatch:
    """The answer of :meth:`AddressBook.lookup`.

    Attributes
    ----------
    query
        What was asked.
    address
        The address found, as the list writes it.
    method
        ``"exact"``, ``"loose"`` or ``"fuzzy"``.
    score
        100 for exact and loose matches, the street's similarity (0–100) for fuzzy ones.
    entries
        Every entry of that address (an address may have several carriers).
    """

    query: str
    address: str
    method: Literal["exact", "loose", "fuzzy"]
    score: float
    entries: tuple[AddressEntry, ...]

    @property
    def nodes(self) -> tuple[int, ...]:
        """The routable nodes of all entries, best first, without repeats."""
        return tuple(dict.fromkeys(n for e in self.entries for n in e.nodes))

    @property
    def positions(self) -> tuple[tuple[float, float], ...]:
        """(lat, lon) of the carriers, where known."""
        return tuple((e.lat, e.lon) for e in self.entries if e.lat is not None and e.lon is not None)


class AddressBook:
    """Addresses and the nodes they lead to, looked up as a user types them.

    Parameters
    ----------
    entries
        The address list. House-number ranges (``Berliner Tor 5-21``) are expanded as
        :func:`expand_housenumber` says unless an entry of their own exists.

    Examples
    --------
    >>> book = AddressBook([AddressEntry("Stiftstraße 69", nodes=(7156477916,))])
    >>> book.lookup("stiftstrasse 69").nodes
    (7156477916,)
    """

    #: A fuzzy street match must score at least this (0–100, Damerau-Levenshtein similarity) …
    FUZZY_MIN_SCORE = 85.0
    #: … and beat the next different street by this margin, else the query is ambiguous.
    FUZZY_MARGIN = 5.0

    def __init__(self, entries: Iterable[AddressEntry], *, max_range_span: int = 200) -> None:
        self.entries: tuple[AddressEntry, ...] = tuple(entries)
        exact: dict[str, list[AddressEntry]] = {}
        specific: dict[str, list[AddressEntry]] = {}
        ranged: dict[str, list[AddressEntry]] = {}
        for entry in self.entries:
            exact.setdefault(entry.address, []).append(entry)
            (ranged if entry.range else specific).setdefault(address_key(entry.address), []).append(entry)
        for entry in self.entries:
            # a station is also found without its "U"/"S" (and with it when the map has none)
            if entry.kind == "station":
                key = address_key(strip_station_prefix(entry.address))
                if key not in specific or all(e.kind == "station" for e in specific[key]):
                    bucket = specific.setdefault(key, [])
                    if entry not in bucket:
                        bucket.append(entry)
        for entry in self.entries:
            street, number = split_address(entry.address)
            if number is None or not _RANGE.match(number):
                continue
            for part in expand_housenumber(number, max_span=max_range_span)[1]:
                derived = f"{street} {part}"
                ranged.setdefault(address_key(derived), []).append(
                    AddressEntry(
                        derived, entry.street, part, entry.housename, entry.nodes, entry.lat, entry.lon,
                        entry.source, entry.distance_m, entry.distances_m, number, entry.kind, entry.doors,
                    )
                )  # fmt: skip
        self._exact = exact
        self._loose: dict[str, list[AddressEntry]] = dict(ranged)
        self._loose.update(specific)  # an address's own entries win over a range's
        self._streets: dict[str, dict[str, str]] = {}  # street key → number key → loose key
        for key in self._loose:
            street_key, number_key = key.split("|", 1)
            self._streets.setdefault(street_key, {})[number_key] = key

    def __len__(self) -> int:
        return len(self._loose)

    def __iter__(self) -> Iterator[AddressEntry]:
        return iter(self.entries)

    @classmethod
    def from_file(cls, path: PathLike) -> AddressBook:
        """An address book from an ``.adr`` or ``.json`` address list."""
        return cls(read_address_list(path))

    @classmethod
    def from_osm(
        cls, data: OsmData, *, walkable: Collection[int] | None = None, options: AddressOptions | None = None
    ) -> AddressBook:
        """An address book resolved from OSM data (see :func:`addresses_from_osm`)."""
        options = options if options is not None else AddressOptions()
        resolution = addresses_from_osm(data, walkable=walkable, options=options)
        return cls(resolution.entries, max_range_span=options.max_range_span)

    def addresses(self) -> list[str]:
        """Every address the book knows (ranges expanded), sorted."""
        return sorted({entries[0].address for entries in self._loose.values()}, key=_natural_key)

    def _match(self, query: str, key: str, method: Literal["exact", "loose", "fuzzy"], score: float) -> AddressMatch:
        entries = tuple(self._loose[key])
        return AddressMatch(query, entries[0].address, method, score, entries)

    def lookup(self, text: str) -> AddressMatch:
        """Find an address: exact, then loose, then fuzzy on the street name.

        Raises
        ------
        ParameterError
            ``text`` is empty.
        AddressNotFoundError
            Nothing matches well enough, or several streets match equally; ``candidates``
            lists the closest addresses.
        """
        if not isinstance(text, str) or not text.strip():
            raise ParameterError("address: expected a street and house number, got an empty text")
        query = text.strip()
        if query in self._exact:
            entries = tuple(self._exact[query])
            return AddressMatch(query, query, "exact", 100.0, entries)
        key = address_key(query)
        if key in self._loose:
            return self._match(query, key, "loose", 100.0)
        bare = address_key(strip_station_prefix(query))
        if bare in self._loose and any(e.kind == "station" for e in self._loose[bare]):
            return self._match(query, bare, "loose", 100.0)
        try:
            return self._fuzzy(query, key)
        except AddressNotFoundError:
            if bare == key:
                raise
        return self._fuzzy(query, bare)

    def _fuzzy(self, query: str, key: str) -> AddressMatch:
        street_key, number_key = key.split("|", 1)
        scored = self._score_streets(street_key)
        with_number = [(s, k) for s, k in scored if number_key in self._streets[k]]
        if with_number and with_number[0][0] >= self.FUZZY_MIN_SCORE:
            best_score, best_street = with_number[0]
            rivals = [s for s, k in with_number[1:] if k != best_street]
            if not rivals or rivals[0] < best_score - self.FUZZY_MARGIN:
                return self._match(query, self._streets[best_street][number_key], "fuzzy", best_score)
            close = [(self._loose[self._streets[k][number_key]][0].address, s) for s, k in with_number]
            raise AddressNotFoundError(
                query, [c for c in close if c[1] >= best_score - self.FUZZY_MARGIN], ambiguous=True
            )
        raise AddressNotFoundError(query, self.candidates(query))

    def _score_streets(self, street_key: str) -> list[tuple[float, str]]:
        from rapidfuzz import process
        from rapidfuzz.distance import DamerauLevenshtein

        if not street_key:
            return []
        # Damerau-Levenshtein counts a swapped pair of letters ("Hauptsrtaße") as one typo.
        results = process.extract(
            street_key, list(self._streets), scorer=DamerauLevenshtein.normalized_similarity, limit=None
        )
        scored = ((round(100.0 * float(score), 1), name) for name, score, _ in results)
        return sorted(scored, key=lambda r: (-r[0], r[1]))

    def candidates(self, text: str, *, limit: int = 5) -> list[tuple[str, float]]:
        """The closest known addresses to ``text`` with scores (0–100), best first.

        Streets are ranked by similarity; within a well-matching street, house numbers
        closest in value to the one asked for come first.
        """
        from rapidfuzz import fuzz, process

        key = address_key(text)
        street_key, number_key = key.split("|", 1)
        wanted = re.match(r"\d+", number_key)
        ranked: list[tuple[float, float, str]] = []
        for score, street in self._score_streets(street_key)[:3]:
            if score < 60:
                continue
            for num_key, loose_key in self._streets[street].items():
                digits = re.match(r"\d+", num_key)
                gap = abs(int(digits.group()) - int(wanted.group())) if digits and wanted else 1e9
                ranked.append((-score, gap, loose_key))
        if not ranked:
            matches = process.extract(key, list(self._loose), scorer=fuzz.WRatio, limit=limit)
            return [(self._loose[k][0].address, round(float(s), 1)) for k, s, _ in matches if s > 0]
        ranked.sort()
        out = []
        for negative, _, loose_key in ranked[:limit]:
            out.append((self._loose[loose_key][0].address, round(-negative, 1)))
        return out
