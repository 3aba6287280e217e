"""The navigation tags of SPEC §5 in one place: allowed values and parsers for real-world values.

validate, augment, mesh and route all import these, so "allowed" and "parsable"
mean the same everywhere (see ``docs/tags.md``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from types import MappingProxyType

__all__ = [
    "ADDRESS_KEYS",
    "ALLOWED_BARRIER",
    "ALLOWED_HIGHWAY",
    "ALLOWED_SURFACE",
    "BARRIER_HEIGHTS",
    "DEFAULT_BUILDING_HEIGHT",
    "LEVEL_HEIGHT",
    "NODE_ATTRIBUTES",
    "PLACE_KEYS",
    "STATION_PUBLIC_TRANSPORT",
    "STATION_RAILWAY",
    "WAY_ATTRIBUTES",
    "building_height_m",
    "format_number",
    "parse_incline_deg",
    "parse_length_m",
    "parse_number",
    "parse_width",
]

#: SPEC §5: kinds of way the router knows.
ALLOWED_HIGHWAY: tuple[str, ...] = ("footway", "service", "living_street", "residential", "steps")
#: SPEC §5: surfaces the router knows.
ALLOWED_SURFACE: tuple[str, ...] = ("asphalt", "paving_stones", "compacted", "gravel", "cobblestone", "sand")
#: SPEC §5: obstacles at a node.
ALLOWED_BARRIER: tuple[str, ...] = ("bollard", "lift_gate", "tree")

#: Usual heights (m) of linear barriers without a ``height`` tag (the simulator's walls, the drive's
#: low barriers); kinds not listed (``kerb``, ``gate`` …) are not modelled as walls.
BARRIER_HEIGHTS: Mapping[str, float] = MappingProxyType(
    {
        "wall": 1.5,
        "fence": 1.2,
        "hedge": 1.0,
        "retaining_wall": 0.8,
        "city_wall": 3.0,
        "guard_rail": 0.75,
        "handrail": 1.0,
        "railing": 1.0,
        "jersey_barrier": 0.8,
    }
)
#: The attributes every walkable way carries after augment, in .nav order.
WAY_ATTRIBUTES: tuple[str, ...] = ("highway", "surface", "width", "slope", "hazard")
#: Node attributes the .nav file knows.
NODE_ATTRIBUTES: tuple[str, ...] = ("barrier", "curb")
ADDRESS_KEYS: tuple[str, ...] = ("addr:street", "addr:housenumber", "addr:housename")
#: Keys whose value says what a named element is as a destination (issue 16's named places:
#: ``sgd.map.addresses.place_kind``; ``sgd.osm.extract`` takes them from OSM).
PLACE_KEYS: tuple[str, ...] = ("amenity", "shop", "office", "healthcare", "craft", "tourism", "leisure")
#: ``railway`` and ``public_transport`` values that make a named element a station.
STATION_RAILWAY: frozenset[str] = frozenset({"station", "subway_entrance", "halt", "tram_stop"})
STATION_PUBLIC_TRANSPORT: frozenset[str] = frozenset({"station", "stop_position", "stop_area"})

_NUMBER = r"[-+]?(?:\d+(?:[.,]\d*)?|[.,]\d+)"
_LENGTH = re.compile(rf"^\s*({_NUMBER})\s*(m|metres?|meters?|cm|mm|km|ft|feet|'|\"|in)?\s*$", re.IGNORECASE)
_FEET_INCHES = re.compile(r"^\s*(\d+)\s*'\s*(\d+(?:\.\d+)?)\s*\"\s*$")
_LENGTH_FACTORS = {
    None: 1.0,
    "m": 1.0,
    "metre": 1.0,
    "metres": 1.0,
    "meter": 1.0,
    "meters": 1.0,
    "cm": 0.01,
    "mm": 0.001,
    "km": 1000.0,
    "ft": 0.3048,
    "feet": 0.3048,
    "'": 0.3048,
    '"': 0.0254,
    "in": 0.0254,
}
_INCLINE = re.compile(rf"^\s*({_NUMBER})\s*(%|°|deg|degrees?)?\s*$", re.IGNORECASE)


def _to_float(text: str) -> float:
    # A decimal comma ("2,5") is common in German-speaking OSM data.
    return float(text.replace(",", "."))


def parse_number(value: str | None) -> float | None:
    """A plain finite number (``"1.5"``, ``"2,5"``), else None."""
    if value is None:
        return None
    text = value.strip()
    if not re.fullmatch(_NUMBER, text):
        return None
    number = _to_float(text)
    return number if math.isfinite(number) else None


def parse_length_m(value: str | None) -> float | None:
    """A length in metres from OSM notations, else None.

    Accepts ``1.5``, ``1.0 m``, ``2,5``, ``150 cm``, ``3'`` (feet), ``3'6"``, ``12 ft``.
    Negative lengths are not lengths (None).

    Examples
    --------
    >>> parse_length_m("150 cm"), parse_length_m("3'"), parse_length_m("wide")
    (1.5, 0.9144, None)
    """
    if value is None:
        return None
    feet_inches = _FEET_INCHES.match(value)
    if feet_inches:
        return round(float(feet_inches.group(1)) * 0.3048 + float(feet_inches.group(2)) * 0.0254, 6)
    match = _LENGTH.match(value)
    if not match:
        return None
    number = _to_float(match.group(1))
    unit = match.group(2).lower() if match.group(2) else None
    metres = number * _LENGTH_FACTORS[unit]
    if not math.isfinite(metres) or metres < 0:
        return None
    return round(metres, 6)


def parse_width(value: str | None) -> float | None:
    """A way's width in metres (see :func:`parse_length_m`); zero is not a width."""
    metres = parse_length_m(value)
    return metres if metres is not None and metres > 0 else None


def parse_incline_deg(value: str | None, *, up_down_deg: float | None = None) -> float | None:
    """An OSM ``incline`` as degrees (positive = uphill in the way's direction), else None.

    ``5%`` → atan(0.05) in degrees; ``-3°``/``-3 deg`` → -3; a bare number is read as
    percent (the OSM default). ``up``/``down`` (no magnitude) give ``±up_down_deg``
    when it is given, else None; ``0``/``flat``/``no`` give 0.
    """
    if value is None:
        return None
    text = value.strip().lower()
    if text in ("flat", "no", "0"):
        return 0.0
    if text in ("up", "down"):
        if up_down_deg is None:
            return None
        return abs(up_down_deg) if text == "up" else -abs(up_down_deg)
    match = _INCLINE.match(text)
    if not match:
        return None
    number = _to_float(match.group(1))
    unit = match.group(2)
    degrees = math.degrees(math.atan(number / 100.0)) if unit in (None, "%") else number
    if not math.isfinite(degrees) or abs(degrees) >= 90:
        return None
    return round(degrees, 4)


def format_number(value: float) -> str:
    """A number as tags write it: no trailing zeros (``1.5``, ``3``, ``0.1``)."""
    if not math.isfinite(value):
        raise ValueError(f"value: {value} is not finite")
    text = f"{value:.6f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


#: Storey height (m) for ``building:levels``.
LEVEL_HEIGHT = 3.0
#: Height (m) of a building with neither ``height`` nor ``building:levels``.
DEFAULT_BUILDING_HEIGHT = 10.0


def building_height_m(tags: Mapping[str, str]) -> float:
    """A building's height (m): ``height``, else (``building:levels`` + ½ ``roof:levels``) × 3 m, else 10 m."""
    height = parse_length_m(tags.get("height"))
    if height is not None and height > 0:
        return height
    levels = parse_number(tags.get("building:levels"))
    if levels is not None and levels > 0:
        roof = parse_number(tags.get("roof:levels")) or 0.0
        return (levels + max(roof, 0.0) * 0.5) * LEVEL_HEIGHT
    return DEFAULT_BUILDING_HEIGHT
