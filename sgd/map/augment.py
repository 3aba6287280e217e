"""Enrich OSM data with what navigation needs (SPEC §5, thesis §7.3 and table 7.2).

:func:`augment_osm` normalises and completes the navigation attributes, applies the
operator's overlay (corrections and closures, :mod:`sgd.map.overlay`) and joins addresses to
routable nodes (:mod:`sgd.map.addresses`). The contract of the result is ``docs/tags.md``:

- every *walkable* highway way (its mapped ``highway`` is in the SPEC list) carries
  ``highway``, ``surface``, ``width``, ``slope`` and ``hazard`` with allowed values; other
  highway ways get ``sgd:walkable=no`` and are left alone;
- barrier nodes carry a SPEC ``barrier`` (or lose a non-obstacle one such as ``kerb``, kept
  in ``sgd:orig:barrier``); kerbs give ``curb`` (metres);
- every value augment writes is marked ``sgd:source:<key>=osm|mapped|parsed|default|rule|overlay``,
  the OSM original kept in ``sgd:orig:<key>`` whenever the key existed;
- closures are marks (``sgd:closed=yes`` …), never deletions; those whose ``until`` has passed
  are not written;
- routable nodes used by an address get ``sgd:address=<address>[;<address>…]``.

Idempotence: augment first undoes its own earlier work (restores ``sgd:orig:*``, drops what
it invented and its ``sgd:*`` marks, keeps closures it did not write), then computes everything
again from the rules. So augmenting an augmented file gives the same file, and a changed
rules or overlay file takes effect on re-run. A value edited by hand after augment counts as
OSM's once its ``sgd:source:<key>`` tag is removed.

The rules are YAML (:func:`read_rules`); the shipped default, ``sgd/data/augment_rules.yaml``,
documents every choice (value maps, defaults, hazard rules).
"""

from __future__ import annotations

import datetime as dt
import logging
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache
from types import MappingProxyType
from typing import Any

from sgd.errors import InputError, ParameterError
from sgd.fileio import PathLike, load_yaml, read_yaml_file
from sgd.map.addresses import AddressOptions, AddressResolution, addresses_from_osm
from sgd.map.overlay import Closure, Overlay, format_utc
from sgd.osm.model import Node, OsmData, OsmHeader, Relation, Way
from sgd.osm.tagmatch import TagCondition, any_condition_holds, conditions_from_yaml, osm_string
from sgd.osm.tags import (
    ALLOWED_BARRIER,
    ALLOWED_HIGHWAY,
    ALLOWED_SURFACE,
    format_number,
    parse_incline_deg,
    parse_length_m,
    parse_number,
    parse_width,
)

__all__ = [
    "SOURCES",
    "AugmentResult",
    "AugmentRules",
    "AugmentSummary",
    "HazardRule",
    "RoadRules",
    "RulesError",
    "augment_osm",
    "default_rules",
    "read_rules",
    "restore_osm_tags",
    "rules_from_yaml",
]

log = logging.getLogger(__name__)

#: The values of ``sgd:source:<key>`` (docs/tags.md).
SOURCES: tuple[str, ...] = ("osm", "mapped", "parsed", "default", "rule", "overlay")
_COUNTED_KEYS = ("highway", "surface", "width", "slope", "hazard", "barrier", "curb")
_OWN_KEYS = ("sgd:walkable", "sgd:hazard:rules", "sgd:address")
_CLOSURE_KEYS = ("sgd:closed", "sgd:closed:reason", "sgd:closed:from", "sgd:closed:until", "sgd:closed:id")
#: A curb higher than this is not a kerb (a wall, a typo in centimetres): not believed.
_MAX_CURB_M = 0.5


class RulesError(InputError):
    """A rules file cannot be used; the message names the file and the entry."""


# -- rules --------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class HazardRule:
    """``value`` is added to a way's hazard when the rule holds.

    ``tags``: conditions on the way (OR); ``node``: one of the way's nodes meets one of
    these; ``node_on_way``: that node also lies on another way meeting one of these.
    """

    name: str
    value: float
    tags: tuple[TagCondition, ...] = ()
    node: tuple[TagCondition, ...] = ()
    node_on_way: tuple[TagCondition, ...] = ()


@dataclass(frozen=True, slots=True)
class RoadRules:
    """How car roads are walked (their sidewalks) and crossed (``roads:`` in the rules file)."""

    carriageway: frozenset[str] = frozenset()
    untagged_sidewalks: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({"*": "none"}))
    #: no sidewalk is assumed on an untagged road meeting one of these (a road tunnel)
    untagged_not_when: tuple[TagCondition, ...] = ()
    #: the hazard of an assumed (inferred) sidewalk: the profile's ``hazard`` factor weighs it
    inferred_hazard: float = 0.0
    sidewalk_width_m: float = 2.0
    lane_width_m: float = 3.0
    width_m: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({"*": 6.0}))
    lanes: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({"*": 2.0}))
    maxspeed_kmh: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({"*": 50.0}))
    surface: str = "paving_stones"


@dataclass(frozen=True, slots=True)
class AugmentRules:
    """The rules of :func:`augment_osm` (see ``sgd/data/augment_rules.yaml`` for their meaning).

    Tables keyed by highway are looked up with the way's OSM value first, then its mapped
    value, then ``"*"``.
    """

    highway_map: Mapping[str, str | None]
    highway_unknown: str | None
    not_walkable: tuple[TagCondition, ...]
    surface_map: Mapping[str, str]
    surface_default: Mapping[str, str]
    width_default: Mapping[str, float]
    width_plausible: tuple[float, float]
    slope_up_down: Mapping[str, float]
    slope_missing: float
    hazard_rules: tuple[HazardRule, ...]
    barrier_map: Mapping[str, str | None]
    barrier_unknown: str | None
    barrier_from_tags: tuple[tuple[tuple[TagCondition, ...], str], ...]
    curb_heights: Mapping[str, float]
    curb_unknown: float
    addresses: AddressOptions = field(default_factory=AddressOptions)
    roads: RoadRules = field(default_factory=RoadRules)
    source: str = "<rules>"


def _section(obj: Mapping[str, Any], key: str, where: str) -> dict[str, Any]:
    value = obj.get(key)
    if not isinstance(value, dict):
        raise RulesError(f"{where}: section {key}: is missing or not a mapping")
    return value


def _table(obj: Any, where: str, *, allowed: tuple[str, ...] | None, nullable: bool) -> dict[str, Any]:
    if not isinstance(obj, dict):
        raise RulesError(f"{where}: expected a mapping of OSM values")
    out: dict[str, Any] = {}
    for key, value in obj.items():
        name = osm_string(key, what=where)
        if value is None:
            if not nullable:
                raise RulesError(f"{where}.{name}: null is not allowed here")
            out[name] = None
            continue
        if allowed is not None:
            text = osm_string(value, what=f"{where}.{name}")
            if text not in allowed:
                raise RulesError(f"{where}.{name}: {text!r} is not one of {', '.join(allowed)}")
            out[name] = text
        else:
            out[name] = _number(value, f"{where}.{name}")
    return out


def _number(value: Any, where: str, *, minimum: float | None = 0.0) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RulesError(f"{where}: expected a number, got {value!r:.80}")
    number = float(value)
    if number != number or number in (float("inf"), float("-inf")):
        raise RulesError(f"{where}: expected a finite number, got {value!r:.80}")
    if minimum is not None and number < minimum:
        raise RulesError(f"{where}: must be ≥ {minimum:g}, got {value!r:.80}")
    return number


def _need_star(table: Mapping[str, Any], where: str) -> None:
    if "*" not in table:
        raise RulesError(f'{where}: needs a "*" entry (the default for every other highway)')


def _conditions(obj: Any, where: str) -> tuple[TagCondition, ...]:
    try:
        return conditions_from_yaml(obj, what=where)
    except ParameterError as exc:
        raise RulesError(str(exc)) from None


def rules_from_yaml(obj: Any, *, source: str = "<rules>") -> AugmentRules:
    """:class:`AugmentRules` from a parsed rules file.

    Raises
    ------
    RulesError
        A missing section, a mapped value outside the SPEC lists, a bad number or
        condition; the message names ``source`` and the entry.
    """
    if not isinstance(obj, dict):
        raise RulesError(f"{source}: expected a mapping of sections (highway:, surface:, …)")
    if obj.get("version") != 1:
        raise RulesError(f"{source}: version: expected 1, got {obj.get('version')!r}")
    try:
        highway = _section(obj, "highway", source)
        highway_map = _table(highway.get("map"), f"{source}: highway.map", allowed=ALLOWED_HIGHWAY, nullable=True)
        unknown_highway = highway.get("unknown")
        if unknown_highway is not None and unknown_highway not in ALLOWED_HIGHWAY:
            raise RulesError(f"{source}: highway.unknown: {unknown_highway!r} is not one of {ALLOWED_HIGHWAY}")

        surface = _section(obj, "surface", source)
        surface_map = _table(surface.get("map"), f"{source}: surface.map", allowed=ALLOWED_SURFACE, nullable=False)
        surface_default = _table(
            surface.get("default"), f"{source}: surface.default", allowed=ALLOWED_SURFACE, nullable=False
        )
        _need_star(surface_default, f"{source}: surface.default")

        width = _section(obj, "width", source)
        width_default = _table(width.get("default"), f"{source}: width.default", allowed=None, nullable=False)
        _need_star(width_default, f"{source}: width.default")
        if any(v <= 0 for v in width_default.values()):
            raise RulesError(f"{source}: width.default: widths must be positive")
        plausible = width.get("plausible_m", [0.3, 50.0])
        if not (isinstance(plausible, list) and len(plausible) == 2):
            raise RulesError(f"{source}: width.plausible_m: expected [min, max]")
        low, high = (_number(v, f"{source}: width.plausible_m") for v in plausible)
        if not low < high:
            raise RulesError(f"{source}: width.plausible_m: min must be less than max")

        slope = _section(obj, "slope", source)
        up_down = _table(slope.get("up_down_deg"), f"{source}: slope.up_down_deg", allowed=None, nullable=False)
        _need_star(up_down, f"{source}: slope.up_down_deg")
        if any(v >= 90 for v in up_down.values()):
            raise RulesError(f"{source}: slope.up_down_deg: degrees must be below 90")
        missing = _number(slope.get("missing_deg", 0.0), f"{source}: slope.missing_deg", minimum=None)

        hazard = _section(obj, "hazard", source)
        rules_obj = hazard.get("rules") or []
        if not isinstance(rules_obj, list):
            raise RulesError(f"{source}: hazard.rules: expected a list")
        hazard_rules = []
        names: set[str] = set()
        for i, rule in enumerate(rules_obj):
            where = f"{source}: hazard.rules[{i}]"
            if not isinstance(rule, dict):
                raise RulesError(f"{where}: expected a mapping with name:, value: and tags:/node:")
            unknown = sorted(set(rule) - {"name", "value", "tags", "node", "node_on_way"})
            if unknown:
                raise RulesError(f"{where}: unknown key(s) {', '.join(unknown)}")
            name = rule.get("name")
            if not isinstance(name, str) or not name or ";" in name:
                raise RulesError(f"{where}: name: expected a word without ';'")
            if name in names:
                raise RulesError(f"{where}: name {name!r} is used twice")
            names.add(name)
            hazard_rule = HazardRule(
                name=name,
                value=_number(rule.get("value"), f"{where}.value"),
                tags=_conditions(rule.get("tags"), f"{where}.tags"),
                node=_conditions(rule.get("node"), f"{where}.node"),
                node_on_way=_conditions(rule.get("node_on_way"), f"{where}.node_on_way"),
            )
            if not hazard_rule.tags and not hazard_rule.node:
                raise RulesError(f"{where}: needs tags: or node: conditions")
            if hazard_rule.node_on_way and not hazard_rule.node:
                raise RulesError(f"{where}: node_on_way: needs node:")
            hazard_rules.append(hazard_rule)

        barrier = _section(obj, "barrier", source)
        barrier_map = _table(barrier.get("map"), f"{source}: barrier.map", allowed=ALLOWED_BARRIER, nullable=True)
        barrier_unknown = barrier.get("unknown")
        if barrier_unknown is not None and barrier_unknown not in ALLOWED_BARRIER:
            raise RulesError(f"{source}: barrier.unknown: {barrier_unknown!r} is not one of {ALLOWED_BARRIER}")
        from_tags = []
        for i, item in enumerate(barrier.get("from_tags") or []):
            where = f"{source}: barrier.from_tags[{i}]"
            if not isinstance(item, dict) or item.get("value") not in ALLOWED_BARRIER:
                raise RulesError(f"{where}: expected tags: and a value: from {', '.join(ALLOWED_BARRIER)}")
            from_tags.append((_conditions(item.get("tags"), f"{where}.tags"), str(item["value"])))

        curb = _section(obj, "curb", source)
        curb_heights = _table(curb.get("kerb_height_m"), f"{source}: curb.kerb_height_m", allowed=None, nullable=False)
        curb_unknown = _number(curb.get("unknown", 0.12), f"{source}: curb.unknown")

        addresses = _section(obj, "addresses", source)
        exclude = addresses.get("entrance_exclude") or []
        if not isinstance(exclude, list):
            raise RulesError(f"{source}: addresses.entrance_exclude: expected a list")
        span = addresses.get("max_range_span", 200)
        if isinstance(span, bool) or not isinstance(span, int) or span < 0:
            raise RulesError(f"{source}: addresses.max_range_span: expected a whole number ≥ 0")
        address_options = AddressOptions(
            max_distance_m=_number(addresses.get("max_distance_m", 30.0), f"{source}: addresses.max_distance_m"),
            entrance_exclude=tuple(osm_string(v, what=f"{source}: addresses.entrance_exclude") for v in exclude),
            snap_exclude=_conditions(addresses.get("snap_exclude"), f"{source}: addresses.snap_exclude"),
            max_range_span=span,
        )
        roads = _road_rules(obj.get("roads"), source)
    except ParameterError as exc:
        raise RulesError(f"{source}: {exc}" if not str(exc).startswith(source) else str(exc)) from None
    return AugmentRules(
        highway_map=MappingProxyType(highway_map),
        highway_unknown=unknown_highway,
        not_walkable=_conditions(highway.get("not_walkable_when"), f"{source}: highway.not_walkable_when"),
        surface_map=MappingProxyType(surface_map),
        surface_default=MappingProxyType(surface_default),
        width_default=MappingProxyType(width_default),
        width_plausible=(low, high),
        slope_up_down=MappingProxyType(up_down),
        slope_missing=missing,
        hazard_rules=tuple(hazard_rules),
        barrier_map=MappingProxyType(barrier_map),
        barrier_unknown=barrier_unknown,
        barrier_from_tags=tuple(from_tags),
        curb_heights=MappingProxyType(curb_heights),
        curb_unknown=curb_unknown,
        addresses=address_options,
        roads=roads,
        source=source,
    )


def _road_rules(obj: Any, source: str) -> RoadRules:
    """The ``roads:`` section (optional: without it no road is walked on its sidewalks)."""
    if obj is None:
        return RoadRules()
    where = f"{source}: roads"
    if not isinstance(obj, dict):
        raise RulesError(f"{where}: expected a mapping")
    carriageway = obj.get("carriageway") or []
    if not isinstance(carriageway, list):
        raise RulesError(f"{where}.carriageway: expected a list of highway values")
    untagged = obj.get("untagged_sidewalks") or {"*": "none"}
    if not isinstance(untagged, dict):
        raise RulesError(f"{where}.untagged_sidewalks: expected a mapping of highway values to none|both")
    untagged_map = {}
    for key, value in untagged.items():
        text = osm_string(value, what=f"{where}.untagged_sidewalks.{key}")
        if text not in ("none", "both"):
            raise RulesError(f"{where}.untagged_sidewalks.{key}: expected none or both, got {text!r}")
        untagged_map[osm_string(key, what=f"{where}.untagged_sidewalks")] = text
    untagged_map.setdefault("*", "none")
    not_when = _conditions(obj.get("untagged_sidewalks_not_when") or [], f"{where}.untagged_sidewalks_not_when")
    tables = {}
    for key in ("width_m", "lanes", "maxspeed_kmh"):
        table = _table(obj.get(key) or {"*": 1.0}, f"{where}.{key}", allowed=None, nullable=False)
        _need_star(table, f"{where}.{key}")
        if any(v <= 0 for v in table.values()):
            raise RulesError(f"{where}.{key}: values must be positive")
        tables[key] = MappingProxyType(table)
    surface = osm_string(obj.get("surface", "paving_stones"), what=f"{where}.surface")
    if surface not in ALLOWED_SURFACE:
        raise RulesError(f"{where}.surface: {surface!r} is not one of {', '.join(ALLOWED_SURFACE)}")
    return RoadRules(
        carriageway=frozenset(osm_string(v, what=f"{where}.carriageway") for v in carriageway),
        untagged_sidewalks=MappingProxyType(untagged_map),
        untagged_not_when=not_when,
        inferred_hazard=_number(obj.get("inferred_sidewalk_hazard", 0.0), f"{where}.inferred_sidewalk_hazard"),
        sidewalk_width_m=_number(obj.get("sidewalk_width_m", 2.0), f"{where}.sidewalk_width_m"),
        lane_width_m=_number(obj.get("lane_width_m", 3.0), f"{where}.lane_width_m"),
        width_m=tables["width_m"],
        lanes=tables["lanes"],
        maxspeed_kmh=tables["maxspeed_kmh"],
        surface=surface,
    )


def read_rules(path: PathLike) -> AugmentRules:
    """Read a rules YAML file (a full replacement of the default; see ``sgd/data/augment_rules.yaml``)."""
    return rules_from_yaml(read_yaml_file(path, error=RulesError), source=str(path))


@cache
def default_rules() -> AugmentRules:
    """The shipped rules, ``sgd/data/augment_rules.yaml``."""
    from importlib.resources import files

    text = files("sgd.data").joinpath("augment_rules.yaml").read_text(encoding="utf-8")
    return rules_from_yaml(load_yaml(text, source="augment_rules.yaml", error=RulesError), source="augment_rules.yaml")


# -- summary ------------------------------------------------------------------------------------


@dataclass(slots=True)
class AugmentSummary:
    """What :func:`augment_osm` did, in counts (see :meth:`as_dict` and :meth:`lines`).

    Attributes
    ----------
    walkable
        Walkable highway ways.
    sidewalk_roads
        Roads walked on their sidewalks (``sgd:walkable=sidewalk``), not on their carriageway.
    not_walkable
        Other highway ways, by reason (``"highway=secondary"``, ``"foot=no"``).
    sources
        key → ``sgd:source`` value → how many elements.
    mapped
        key → ``"sett→cobblestone"`` → count.
    unknown
        key → OSM value no rule knows (the fallback was used) → count.
    unparsed
        key → OSM value that could not be read as a number → count.
    hazard_rules
        rule name → ways it holds on.
    restored
        Elements that carried an earlier run's marks (undone before computing again).
    corrections
        ``applied``, ``tags_set``, ``tags_removed``, ``not_found`` (element refs).
    closures
        ``active``, ``future`` (written), ``expired`` (not written), ``not_found``, ``shadowed``
        (another closure won), ``matched`` (closure id → elements marked).
    addresses
        See :meth:`sgd.map.addresses.AddressResolution.summary`.
    """

    walkable: int = 0
    sidewalk_roads: int = 0
    not_walkable: Counter[str] = field(default_factory=Counter)
    sources: dict[str, Counter[str]] = field(default_factory=dict)
    mapped: dict[str, Counter[str]] = field(default_factory=dict)
    unknown: dict[str, Counter[str]] = field(default_factory=dict)
    unparsed: dict[str, Counter[str]] = field(default_factory=dict)
    hazard_rules: Counter[str] = field(default_factory=Counter)
    restored: int = 0
    corrections: dict[str, Any] = field(
        default_factory=lambda: {"applied": 0, "tags_set": 0, "tags_removed": 0, "not_found": []}
    )
    closures: dict[str, Any] = field(
        default_factory=lambda: {
            "active": [],
            "future": [],
            "expired": [],
            "not_found": [],
            "shadowed": [],
            "matched": {},
        }
    )
    addresses: dict[str, Any] = field(default_factory=dict)

    def count(self, key: str, source: str) -> None:
        self.sources.setdefault(key, Counter())[source] += 1

    def note(self, table: dict[str, Counter[str]], key: str, value: str) -> None:
        table.setdefault(key, Counter())[value] += 1

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready dict with every key present and sorted counts."""

        def counts(c: Counter[str]) -> dict[str, int]:
            return dict(sorted(c.items(), key=lambda kv: (-kv[1], kv[0])))

        def per_key(table: dict[str, Counter[str]]) -> dict[str, dict[str, int]]:
            return {k: counts(table[k]) for k in _COUNTED_KEYS if table.get(k)}

        return {
            "ways": {"walkable": self.walkable, "sidewalk_roads": self.sidewalk_roads,
                     "not_walkable": counts(self.not_walkable)},
            "sources": {k: {s: self.sources[k][s] for s in SOURCES if self.sources[k][s]} for k in _COUNTED_KEYS
                        if k in self.sources},
            "mapped": per_key(self.mapped),
            "unknown": per_key(self.unknown),
            "unparsed": per_key(self.unparsed),
            "hazard_rules": counts(self.hazard_rules),
            "restored": self.restored,
            "corrections": self.corrections,
            "closures": self.closures,
            "addresses": self.addresses,
        }  # fmt: skip

    def lines(self) -> list[str]:
        """A short human report, one line per topic."""
        out = []
        not_walkable = ", ".join(f"{k} {v}" for k, v in self.as_dict()["ways"]["not_walkable"].items())
        sidewalks = f", {self.sidewalk_roads} roads walked on their sidewalks" if self.sidewalk_roads else ""
        out.append(
            f"{self.walkable} walkable ways{sidewalks}" + (f"; not walkable: {not_walkable}" if not_walkable else "")
        )
        for key in _COUNTED_KEYS:
            if key not in self.sources:
                continue
            parts = []
            for source in SOURCES:
                n = self.sources[key][source]
                if not n:
                    continue
                text = f"{n} {source}"
                details = []
                if source == "mapped" and self.mapped.get(key):
                    details = [f"{k} {v}" for k, v in sorted(self.mapped[key].items(), key=lambda kv: (-kv[1], kv[0]))]
                if source == "rule" and key == "hazard" and self.hazard_rules:
                    details = [f"{k} {v}" for k, v in sorted(self.hazard_rules.items(), key=lambda kv: (-kv[1], kv[0]))]
                if details:
                    text += f" ({', '.join(details)})"
                parts.append(text)
            for label, table in (("unknown", self.unknown), ("unparsed", self.unparsed)):
                if table.get(key):
                    parts.append(f"{label}: " + ", ".join(f"{v!r} {n}" for v, n in sorted(table[key].items())))
            out.append(f"{key}: " + ", ".join(parts))
        if self.restored:
            out.append(f"{self.restored} elements carried marks of an earlier run (recomputed)")
        c = self.corrections
        if c["applied"] or c["not_found"]:
            text = f"overlay: {c['applied']} corrections ({c['tags_set']} tags set, {c['tags_removed']} removed)"
            if c["not_found"]:
                text += f"; not in the data: {', '.join(c['not_found'])}"
            out.append(text)
        cl = self.closures
        if any(cl[k] for k in ("active", "future", "expired", "not_found", "shadowed")):
            parts = [f"{len(cl[k])} {k.replace('_', ' ')}" for k in ("active", "future", "expired") if cl[k]]
            for k in ("not_found", "shadowed"):
                if cl[k]:
                    parts.append(f"{k.replace('_', ' ')}: {', '.join(cl[k])}")
            out.append("closures: " + ", ".join(parts))
        if self.addresses:
            a = self.addresses
            text = f"addresses: {a['addresses']} ({a['entries']} entries, {a['from_ranges']} from ranges)"
            if a["too_far"]:
                text += f"; {len(a['too_far'])} without a routable node within reach"
            out.append(text)
        return out


@dataclass(frozen=True, slots=True)
class AugmentResult:
    """The augmented data, what was done, and the resolved addresses."""

    data: OsmData
    summary: AugmentSummary
    addresses: AddressResolution


# -- undoing an earlier run ---------------------------------------------------------------------


def _is_own_key(key: str, tags: Mapping[str, str]) -> bool:
    if key.startswith(("sgd:source:", "sgd:orig:", "sgd:road:", "sgd:sidewalk")) or key in _OWN_KEYS:
        return True
    # closures written from an overlay carry their id; a closure set by hand (no id) stays
    return key in _CLOSURE_KEYS and "sgd:closed:id" in tags


def restore_osm_tags(tags: Mapping[str, str]) -> tuple[dict[str, str], bool]:
    """The tags as they were before augment: (tags, whether anything was undone).

    ``sgd:orig:<key>`` goes back into ``<key>``; a value augment invented (no original) is
    dropped; augment's own marks are removed. Other tags keep their order.
    """
    if not any(_is_own_key(k, tags) for k in tags):
        return dict(tags), False
    out = {k: v for k, v in tags.items() if not _is_own_key(k, tags)}
    prefix = "sgd:source:"
    for key, source in tags.items():
        if not key.startswith(prefix):
            continue
        name = key[len(prefix) :]
        if source == "osm":
            continue
        original = tags.get(f"sgd:orig:{name}")
        if original is None:
            out.pop(name, None)
        else:
            out[name] = original
    return out, True


# -- the engine ---------------------------------------------------------------------------------


class _Edit:
    """One element's tags while augment works on them, with provenance."""

    __slots__ = ("before", "extra", "overlaid", "source", "tags", "view")

    def __init__(self, tags: dict[str, str]) -> None:
        self.before = tags  # the OSM view (after undoing an earlier run), before the overlay
        self.tags = dict(tags)
        self.view: dict[str, str] = self.tags  # OSM + overlay, before any rule: what conditions see
        self.source: dict[str, str] = {}
        self.extra: dict[str, str] = {}
        self.overlaid: set[str] = set()

    def put(self, key: str, value: str, source: str) -> None:
        self.tags[key] = value
        self.source[key] = "overlay" if key in self.overlaid else source

    def drop(self, key: str, source: str) -> None:
        self.tags.pop(key, None)
        self.source[key] = source

    def final(self) -> dict[str, str]:
        out = dict(self.tags)
        keys = sorted(self.source)
        for key in keys:
            out[f"sgd:source:{key}"] = self.source[key]
        for key in keys:
            if self.source[key] != "osm" and key in self.before:
                out[f"sgd:orig:{key}"] = self.before[key]
        out.update(self.extra)
        return out


def _value_candidates(value: str) -> list[str]:
    text = value.strip().lower()
    out = [value, text]
    if ";" in text:
        out.append(text.split(";", 1)[0].strip())
    if ":" in out[-1]:
        out.append(out[-1].split(":", 1)[0].strip())
    return list(dict.fromkeys(out))


def _lookup(table: Mapping[str, Any], value: str) -> tuple[bool, Any]:
    for candidate in _value_candidates(value):
        if candidate in table:
            return True, table[candidate]
    return False, None


_SIDEWALK_VALUE = {
    "both": ("yes", "yes"), "yes": ("yes", "yes"), "left": ("yes", "no"), "right": ("no", "yes"),
    "no": ("no", "no"), "none": ("no", "no"), "separate": ("separate", "separate"),
}  # fmt: skip


def _sidewalk_sides(
    tags: Mapping[str, str],
    untagged: Mapping[str, str],
    highway: str,
    *,
    not_when: tuple[TagCondition, ...] = (),
) -> tuple[str | None, str | None]:
    """(left, right): ``yes``, ``no``, ``separate`` or None (unknown) from sidewalk[:side]=*.

    A road without any sidewalk tag gets what ``roads.untagged_sidewalks`` says for its class,
    unless it meets one of ``not_when`` (``roads.untagged_sidewalks_not_when``: a road tunnel).
    """
    left: str | None = None
    right: str | None = None
    tagged = False
    value = tags.get("sidewalk")
    if value is not None:
        tagged = True
        left, right = _SIDEWALK_VALUE.get(value.strip().lower(), (None, None))
    both = tags.get("sidewalk:both")
    if both is not None:
        tagged = True
        if both in ("yes", "no", "separate"):
            left = right = both
    for side in ("left", "right"):
        value = tags.get(f"sidewalk:{side}")
        if value is None:
            continue
        tagged = True
        if value in ("yes", "no", "separate"):
            if side == "left":
                left = value
            else:
                right = value
    if (
        not tagged
        and untagged.get(highway, untagged.get("*", "none")) == "both"
        and not any(c.holds(tags) for c in not_when)
    ):
        return "yes", "yes"
    return left, right


def parse_maxspeed_kmh(value: str | None) -> float | None:
    """OSM ``maxspeed`` in km/h (``50``, ``30 mph``, ``DE:urban``, ``walk``), else None."""
    if value is None:
        return None
    text = value.strip().lower()
    if text.endswith("mph"):
        number = parse_number(text[:-3].strip())
        return number * 1.609344 if number is not None else None
    number = parse_number(text.removesuffix("km/h").strip())
    if number is not None:
        return number if number > 0 else None
    if text == "walk":
        return 7.0
    if text == "none":
        return 130.0
    for marker, speed in (("zone30", 30.0), ("zone:30", 30.0), ("zone20", 20.0), ("living_street", 7.0),
                          ("urban", 50.0), ("rural", 100.0), ("motorway", 130.0)):  # fmt: skip
        if marker in text:
            return speed
    return None


def _by_highway(table: Mapping[str, Any], osm_value: str, mapped: str) -> Any:
    if osm_value in table:
        return table[osm_value]
    if mapped in table:
        return table[mapped]
    return table["*"]


class _Augmenter:
    def __init__(self, data: OsmData, rules: AugmentRules, overlay: Overlay | None, now: dt.datetime) -> None:
        self.data = data
        self.rules = rules
        self.overlay = overlay
        self.now = now
        self.summary = AugmentSummary()
        self.edits: dict[tuple[str, int], _Edit] = {}
        for element in data.elements():
            tags, restored = restore_osm_tags(element.tags)
            if restored:
                self.summary.restored += 1
            self.edits[(element.type, element.id)] = _Edit(tags)
        self.node_ways: dict[int, list[int]] = {}
        for way in data.ways.values():
            for ref in dict.fromkeys(way.nodes):
                self.node_ways.setdefault(ref, []).append(way.id)
        self.walkable: set[int] = set()
        self.sidewalk_roads: set[int] = set()

    # -- overlay corrections -----------------------------------------------------------------

    def apply_corrections(self) -> None:
        if self.overlay is None:
            return
        stats = self.summary.corrections
        for correction in self.overlay.corrections:
            edit = self.edits.get((correction.type, correction.id))
            if edit is None:
                log.warning("%s: %s is not in the data; correction skipped", self.overlay.source, correction.ref)
                stats["not_found"].append(correction.ref)
                continue
            stats["applied"] += 1
            for key, value in correction.set:
                edit.overlaid.add(key)
                edit.put(key, value, "overlay")
                stats["tags_set"] += 1
            for key in correction.remove:
                if key not in edit.tags:
                    continue
                stats["tags_removed"] += 1
                edit.drop(key, "overlay")
                # a removed key that augment computes is computed afresh (from the rules)
                edit.overlaid.discard(key)

    def freeze_views(self) -> None:
        """Conditions see OSM's values (after the overlay), not the values rules write."""
        for edit in self.edits.values():
            edit.view = dict(edit.tags)

    # -- ways ----------------------------------------------------------------------------------

    def _overlay_value_error(self, edit_ref: str, key: str, value: str, expected: str) -> InputError:
        source = self.overlay.source if self.overlay is not None else "overlay"
        return InputError(f"{source}: {edit_ref}: {key}={value!r:.80}: {expected}")

    def augment_ways(self) -> None:
        rules = self.rules
        summary = self.summary
        for way in self.data.ways.values():
            edit = self.edits[("way", way.id)]
            osm_highway = edit.tags.get("highway")
            if osm_highway is None:
                continue
            found, mapped = _lookup(rules.highway_map, osm_highway)
            if not found:
                if osm_highway in ALLOWED_HIGHWAY:
                    found, mapped = True, osm_highway
                else:
                    mapped = rules.highway_unknown
                    summary.note(summary.unknown, "highway", osm_highway)
                    log.warning(
                        "way %d: unknown highway=%s (rules say: %s)", way.id, osm_highway, mapped or "not walkable"
                    )
            if osm_highway in rules.roads.carriageway:
                self._road(edit, osm_highway)
                sides = _sidewalk_sides(
                    edit.view, rules.roads.untagged_sidewalks, osm_highway, not_when=rules.roads.untagged_not_when
                )
                if "yes" in sides:
                    blocking = next((c for c in rules.not_walkable if c.holds(edit.view)), None)
                    if blocking is not None:
                        summary.not_walkable[blocking.describe()] += 1
                        edit.extra["sgd:walkable"] = "no"
                        continue
                    self._sidewalks(way, edit, sides)
                    continue
                if "separate" in sides:
                    summary.not_walkable["sidewalk=separate"] += 1
                    edit.extra["sgd:walkable"] = "no"
                    continue
            if mapped is None:
                summary.not_walkable[f"highway={osm_highway}"] += 1
                edit.extra["sgd:walkable"] = "no"
                continue
            blocking = next((c for c in rules.not_walkable if c.holds(edit.view)), None)
            if blocking is not None:
                summary.not_walkable[blocking.describe()] += 1
                edit.extra["sgd:walkable"] = "no"
                continue
            self.walkable.add(way.id)
            summary.walkable += 1
            self._set(edit, "highway", mapped, "osm" if mapped == osm_highway else "mapped", osm_highway)
            self._surface(way, edit, osm_highway, mapped)
            self._width(way, edit, osm_highway, mapped)
            self._slope(way, edit, osm_highway, mapped)
            self._hazard(way, edit)

    def _road(self, edit: _Edit, osm_highway: str) -> None:
        """A car road's carriageway width, lanes and speed (sgd:road:*), for sidewalks and crossings."""
        roads = self.rules.roads
        tags = edit.view
        lanes = parse_number(tags.get("lanes"))
        if lanes is None or not 1 <= lanes <= 20:
            lanes = _by_highway(roads.lanes, osm_highway, "")
        width = parse_width(tags.get("width"))
        low, high = self.rules.width_plausible
        if width is None or not low <= width <= high:
            width = (
                lanes * roads.lane_width_m
                if parse_number(tags.get("lanes")) is not None
                else _by_highway(roads.width_m, osm_highway, "")
            )
        speed = parse_maxspeed_kmh(tags.get("maxspeed"))
        if speed is None:
            speed = _by_highway(roads.maxspeed_kmh, osm_highway, "")
        edit.extra["sgd:road:width"] = format_number(round(float(width), 2))
        edit.extra["sgd:road:lanes"] = format_number(round(float(lanes)))
        edit.extra["sgd:road:maxspeed"] = format_number(round(float(speed)))

    def _sidewalks(self, way: Way, edit: _Edit, sides: tuple[str | None, str | None]) -> None:
        """Mark a road walked on its sidewalks (mesh places them beside the carriageway)."""
        roads = self.rules.roads
        tags = edit.view
        self.sidewalk_roads.add(way.id)
        self.summary.sidewalk_roads += 1
        left, right = (s == "yes" for s in sides)
        edit.extra["sgd:walkable"] = "sidewalk"
        edit.extra["sgd:sidewalk"] = "both" if left and right else ("left" if left else "right")
        tagged = any(k == "sidewalk" or k.startswith("sidewalk:") for k in tags)
        edit.extra["sgd:sidewalk:source"] = "osm" if tagged else "rule"
        if not tagged and roads.inferred_hazard > 0:
            # an assumed sidewalk may not exist: the profile's hazard factor weighs the doubt
            edit.extra["sgd:sidewalk:hazard"] = format_number(roads.inferred_hazard)
        for side, present in (("left", left), ("right", right)):
            if not present:
                continue
            width = None
            for key in (f"sidewalk:{side}:width", "sidewalk:both:width", "sidewalk:width"):
                width = parse_width(tags.get(key))
                if width is not None and width <= 10:
                    break
                width = None
            edit.extra[f"sgd:sidewalk:{side}:width"] = format_number(width or roads.sidewalk_width_m)
        surface = roads.surface
        for key in ("sidewalk:surface", "sidewalk:both:surface", "sidewalk:left:surface", "sidewalk:right:surface"):
            value = tags.get(key)
            if value is not None:
                found, target = _lookup(self.rules.surface_map, value)
                if found:
                    surface = target
                elif value in ALLOWED_SURFACE:
                    surface = value
                break
        edit.extra["sgd:sidewalk:surface"] = surface
        slope = parse_incline_deg(tags.get("incline"), up_down_deg=_by_highway(self.rules.slope_up_down, "", ""))
        edit.extra["sgd:sidewalk:slope"] = format_number(round(slope, 2) if slope is not None else 0.0)

    def _set(self, edit: _Edit, key: str, value: str, source: str, original: str | None = None) -> None:
        edit.put(key, value, source)
        final = edit.source[key]
        self.summary.count(key, final)
        if final == "mapped" and original is not None:
            self.summary.note(self.summary.mapped, key, f"{original}→{value}")

    def _surface(self, way: Way, edit: _Edit, osm_highway: str, mapped: str) -> None:
        value = edit.tags.get("surface")
        if value is not None:
            found, target = _lookup(self.rules.surface_map, value)
            if not found and value in ALLOWED_SURFACE:
                found, target = True, value
            if found:
                self._set(edit, "surface", target, "osm" if target == value else "mapped", value)
                return
            if "surface" in edit.overlaid:
                raise self._overlay_value_error(
                    f"way/{way.id}", "surface", value, f"not one of {', '.join(ALLOWED_SURFACE)} or a mapped value"
                )
            self.summary.note(self.summary.unknown, "surface", value)
            log.warning("way %d: unknown surface=%s; using the default", way.id, value)
        self._set(edit, "surface", _by_highway(self.rules.surface_default, osm_highway, mapped), "default")

    def _width(self, way: Way, edit: _Edit, osm_highway: str, mapped: str) -> None:
        value = edit.tags.get("width")
        if value is not None:
            metres = parse_width(value)
            low, high = self.rules.width_plausible
            if metres is not None and low <= metres <= high:
                text = format_number(metres)
                self._set(edit, "width", text, "osm" if text == value else "parsed")
                return
            if "width" in edit.overlaid:
                raise self._overlay_value_error(f"way/{way.id}", "width", value, f"not a width in {low:g}–{high:g} m")
            self.summary.note(self.summary.unparsed, "width", value)
            log.warning("way %d: width=%s is not a plausible width; using the default", way.id, value)
        default = _by_highway(self.rules.width_default, osm_highway, mapped)
        self._set(edit, "width", format_number(default), "default")

    def _slope(self, way: Way, edit: _Edit, osm_highway: str, mapped: str) -> None:
        existing = edit.tags.get("slope")
        if existing is not None:
            number = parse_number(existing)
            if number is not None and abs(number) < 90:
                text = format_number(number)
                self._set(edit, "slope", text, "osm" if text == existing else "parsed")
                return
            if "slope" in edit.overlaid:
                raise self._overlay_value_error(f"way/{way.id}", "slope", existing, "not a number of degrees")
            self.summary.note(self.summary.unparsed, "slope", existing)
        incline = edit.tags.get("incline")
        if incline is None:
            self._set(edit, "slope", format_number(self.rules.slope_missing), "default")
            return
        if incline.strip().lower() in ("up", "down"):
            magnitude = _by_highway(self.rules.slope_up_down, osm_highway, mapped)
            degrees = parse_incline_deg(incline, up_down_deg=magnitude)
            assert degrees is not None
            self._set(edit, "slope", format_number(degrees), "default")
            return
        degrees = parse_incline_deg(incline)
        if degrees is None:
            self.summary.note(self.summary.unparsed, "slope", f"incline={incline}")
            log.warning("way %d: incline=%s cannot be read; slope %g°", way.id, incline, self.rules.slope_missing)
            self._set(edit, "slope", format_number(self.rules.slope_missing), "default")
            return
        self._set(edit, "slope", format_number(degrees), "parsed")

    def _node_on_other_way(self, node_id: int, way_id: int, conditions: tuple[TagCondition, ...]) -> bool:
        return any(
            other != way_id and any_condition_holds(conditions, self.edits[("way", other)].view)
            for other in self.node_ways.get(node_id, ())
        )

    def _hazard_rule_holds(self, rule: HazardRule, way: Way, tags: Mapping[str, str]) -> bool:
        if rule.tags and not any_condition_holds(rule.tags, tags):
            return False
        if not rule.node:
            return True
        for ref in dict.fromkeys(way.nodes):
            edit = self.edits.get(("node", ref))
            if edit is None or not any_condition_holds(rule.node, edit.view):
                continue
            if not rule.node_on_way or self._node_on_other_way(ref, way.id, rule.node_on_way):
                return True
        return False

    def _hazard(self, way: Way, edit: _Edit) -> None:
        existing = edit.tags.get("hazard")
        if existing is not None:
            number = parse_number(existing)
            if number is not None and number >= 0:
                text = format_number(number)
                self._set(edit, "hazard", text, "osm" if text == existing else "parsed")
                return
            if "hazard" in edit.overlaid:
                raise self._overlay_value_error(f"way/{way.id}", "hazard", existing, "not a number ≥ 0")
        # Rules see the OSM tags (before mapping): highway=cycleway, service=driveway, hazard=<word> …
        fired = [rule for rule in self.rules.hazard_rules if self._hazard_rule_holds(rule, way, edit.view)]
        if not fired:
            self._set(edit, "hazard", "0", "default")
            return
        for rule in fired:
            self.summary.hazard_rules[rule.name] += 1
        self._set(edit, "hazard", format_number(sum(rule.value for rule in fired)), "rule")
        edit.extra["sgd:hazard:rules"] = ";".join(rule.name for rule in fired)

    # -- nodes ---------------------------------------------------------------------------------

    def augment_nodes(self) -> None:
        for node in self.data.nodes.values():
            edit = self.edits[("node", node.id)]
            if not edit.tags:
                continue
            osm_barrier = edit.tags.get("barrier")
            self._barrier(node, edit, osm_barrier)
            self._curb(node, edit, osm_barrier)

    def _barrier(self, node: Node, edit: _Edit, value: str | None) -> None:
        summary = self.summary
        if value is None:
            for conditions, value_from_tags in self.rules.barrier_from_tags:
                if any_condition_holds(conditions, edit.view):
                    self._set(edit, "barrier", value_from_tags, "rule")
                    return
            return
        target: str | None
        found, target = _lookup(self.rules.barrier_map, value)
        if not found and value in ALLOWED_BARRIER:
            found, target = True, value
        if not found:
            if "barrier" in edit.overlaid:
                raise self._overlay_value_error(
                    f"node/{node.id}", "barrier", value, f"not one of {', '.join(ALLOWED_BARRIER)} or a mapped value"
                )
            summary.note(summary.unknown, "barrier", value)
            log.warning("node %d: unknown barrier=%s (rules say: %s)", node.id, value, self.rules.barrier_unknown)
            target = self.rules.barrier_unknown
        if target is None:
            edit.drop("barrier", "overlay" if "barrier" in edit.overlaid else "mapped")
            summary.count("barrier", edit.source["barrier"])
            summary.note(summary.mapped, "barrier", f"{value}→(none)")
            return
        self._set(edit, "barrier", target, "osm" if target == value else "mapped", value)

    def _curb(self, node: Node, edit: _Edit, osm_barrier: str | None) -> None:
        tags = edit.tags
        existing = tags.get("curb")
        if existing is not None:
            metres = parse_length_m(existing)
            if metres is not None and metres <= _MAX_CURB_M:
                text = format_number(metres)
                self._set(edit, "curb", text, "osm" if text == existing else "parsed")
                return
            if "curb" in edit.overlaid:
                raise self._overlay_value_error(f"node/{node.id}", "curb", existing, "not a kerb height in metres")
            self.summary.note(self.summary.unparsed, "curb", existing)
        height = tags.get("kerb:height")
        if height is not None:
            metres = parse_length_m(height)
            if metres is not None and metres <= _MAX_CURB_M:
                self._set(edit, "curb", format_number(metres), "parsed")
                return
            self.summary.note(self.summary.unparsed, "curb", f"kerb:height={height}")
            log.warning("node %d: kerb:height=%s is not a kerb height; using kerb=*", node.id, height)
        kind = tags.get("kerb")
        if kind is None and osm_barrier == "kerb":
            kind = "yes"
        if kind is None:
            if existing is not None or height is not None:
                self._set(edit, "curb", format_number(self.rules.curb_unknown), "default")
            return
        found, metres = _lookup(self.rules.curb_heights, kind)
        if not found:
            self.summary.note(self.summary.unknown, "curb", f"kerb={kind}")
            log.warning("node %d: unknown kerb=%s; curb %g m", node.id, kind, self.rules.curb_unknown)
            metres = self.rules.curb_unknown
        self._set(edit, "curb", format_number(metres), "default")

    # -- closures ------------------------------------------------------------------------------

    def apply_closures(self) -> None:
        if self.overlay is None or not self.overlay.closures:
            return
        stats = self.summary.closures
        wanted: dict[tuple[str, int], list[Closure]] = {}
        for closure in self.overlay.closures:
            state = closure.state(self.now)
            if state == "expired":
                stats["expired"].append(closure.id)
                continue
            targets = self._closure_targets(closure)
            if not targets:
                log.warning("%s: closure %s: %s is not in the data", self.overlay.source, closure.id, closure.target)
                stats["not_found"].append(closure.id)
                continue
            stats[state].append(closure.id)
            stats["matched"][closure.id] = [f"{t}/{i}" for t, i in targets]
            for target in targets:
                wanted.setdefault(target, []).append(closure)
        for target, closures in wanted.items():
            edit = self.edits[target]
            if "sgd:closed" in edit.tags:
                # closed by hand (no sgd:closed:id): that mark stays, the overlay's is not written
                for closure in closures:
                    self._shadow(closure, f"{target[0]}/{target[1]} is already closed by hand")
                continue
            # several closures on one element: the one in force now, else the one starting first
            closures.sort(
                key=lambda c: (c.state(self.now) != "active", c.start or dt.datetime.min.replace(tzinfo=dt.UTC), c.id)
            )
            chosen = closures[0]
            for other in closures[1:]:
                self._shadow(other, f"{target[0]}/{target[1]} is closed by {chosen.id}")
            edit.extra["sgd:closed"] = "yes"
            edit.extra["sgd:closed:reason"] = chosen.reason
            if chosen.start is not None:
                edit.extra["sgd:closed:from"] = format_utc(chosen.start)
            if chosen.until is not None:
                edit.extra["sgd:closed:until"] = format_utc(chosen.until)
            edit.extra["sgd:closed:id"] = chosen.id
        stats["shadowed"] = sorted(set(stats["shadowed"]))

    def _shadow(self, closure: Closure, why: str) -> None:
        log.warning("closure %s: %s", closure.id, why)
        self.summary.closures["shadowed"].append(closure.id)

    def _closure_targets(self, closure: Closure) -> list[tuple[str, int]]:
        if closure.way is not None:
            return [("way", closure.way)] if closure.way in self.data.ways else []
        if closure.node is not None:
            return [("node", closure.node)] if closure.node in self.data.nodes else []
        assert closure.polygon is not None
        import shapely
        from shapely.geometry import LineString, Point, Polygon

        polygon = Polygon([(lon, lat) for lat, lon in closure.polygon])
        if not polygon.is_valid:
            polygon = shapely.make_valid(polygon)
        shapely.prepare(polygon)
        # The routable nodes inside the polygon are closed (route avoids them, so every segment
        # touching them); a way that crosses the polygon with no node inside is closed whole.
        nodes = self.data.nodes
        inside_nodes: set[int] = set()
        crossing_ways: list[int] = []
        for way_id in sorted(self.walkable):
            refs = [r for r in self.data.ways[way_id].nodes if r in nodes]
            if not refs:
                continue
            inside = [r for r in refs if polygon.intersects(Point(nodes[r].lon, nodes[r].lat))]
            if inside:
                inside_nodes.update(inside)
                continue
            if len(refs) > 1 and polygon.intersects(LineString([(nodes[r].lon, nodes[r].lat) for r in refs])):
                crossing_ways.append(way_id)
        return [("node", n) for n in sorted(inside_nodes)] + [("way", w) for w in crossing_ways]


def _copy_with_tags(data: OsmData, tags: Mapping[tuple[str, int], dict[str, str]]) -> OsmData:
    header = data.header
    out = OsmData(
        header=OsmHeader(
            attrs=dict(header.attrs),
            bounds=header.bounds,
            remarks=list(header.remarks),
            notes=list(header.notes),
            meta=dict(header.meta),
        )
    )
    for n in data.nodes.values():
        out.nodes[n.id] = Node(n.id, n.lat, n.lon, tags[("node", n.id)], dict(n.meta))
    for w in data.ways.values():
        out.ways[w.id] = Way(w.id, list(w.nodes), tags[("way", w.id)], dict(w.meta))
    for r in data.relations.values():
        out.relations[r.id] = Relation(r.id, list(r.members), tags[("relation", r.id)], dict(r.meta))
    return out


def augment_osm(
    data: OsmData,
    *,
    rules: AugmentRules | None = None,
    overlay: Overlay | None = None,
    now: dt.datetime | None = None,
) -> AugmentResult:
    """Augment OSM data for navigation (see the module docstring and ``docs/tags.md``).

    Parameters
    ----------
    data
        OSM data (e.g. ``sgd fetch`` output, or an earlier ``augment_osm`` result). Not modified.
    rules
        The rules; default :func:`default_rules`.
    overlay
        The operator's corrections and closures.
    now
        The moment closures are judged at (default: the current time); naive means UTC.

    Returns
    -------
    AugmentResult
        A new :class:`OsmData` with the same elements (ids, geometry, metadata, tag order
        kept; tags added), the summary, and the resolved addresses.

    Raises
    ------
    InputError
        An overlay sets a navigation value that cannot be used (``surface=gravelly``).
    """
    if not isinstance(data, OsmData):
        raise ParameterError(f"data: expected OsmData, got {type(data).__name__}")
    rules = rules if rules is not None else default_rules()
    if now is None:
        now = dt.datetime.now(dt.UTC)
    elif now.tzinfo is None:
        now = now.replace(tzinfo=dt.UTC)
    work = _Augmenter(data, rules, overlay, now)
    work.apply_corrections()
    work.freeze_views()
    work.augment_ways()
    work.augment_nodes()
    work.apply_closures()
    tags = {key: edit.final() for key, edit in work.edits.items()}
    out = _copy_with_tags(data, tags)
    # a road walked on its sidewalks carries addresses too: mesh moves them to the sidewalk on their side
    resolution = addresses_from_osm(out, walkable=work.walkable | work.sidewalk_roads, options=rules.addresses)
    for node_id, names in resolution.node_addresses().items():
        out.nodes[node_id].tags["sgd:address"] = ";".join(names)
    work.summary.addresses = resolution.summary()
    return AugmentResult(data=out, summary=work.summary, addresses=resolution)
