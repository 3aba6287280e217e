"""User profiles (P-9): the factors a route's cost is made of, as plain data.

A profile is a YAML mapping (see ``profiles/default.yaml``, which documents every
key) or a ``<user>`` of the thesis's XML ``users`` file. Only ``default`` defines
everything; every other profile inherits from it and overrides what differs —
nested maps (``surface``, ``highway``, ``right_keeping``, ``limits``) key by key.

:class:`Profile` is the validated, frozen result; :class:`ProfileSet` holds the
profiles by name. Invalid profiles are refused with the file and the offending
key named (``profiles/x.yaml: surface.gravel: must be a positive number``).
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import math
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path
from typing import Any, Literal

from sgd.errors import InputError, NotFoundError, OsmParseError, SgdError
from sgd.fileio import read_yaml_file
from sgd.osm.tags import ALLOWED_HIGHWAY, ALLOWED_SURFACE
from sgd.osm.xmlsafe import check_xml_prefix

__all__ = [
    "CrossingCosts",
    "HardLimits",
    "Profile",
    "ProfileError",
    "ProfileSet",
    "RightKeeping",
    "UnknownProfileError",
    "builtin_profiles",
    "direction_factor",
    "load_profiles",
]

Combine = Literal["product", "sum"]
_TOP_KEYS = {
    "name", "description", "walking_speed", "combine", "surface", "highway", "slope", "hazard", "curb",
    "right_keeping", "limits", "inherits", "crossing",
}  # fmt: skip
_RIGHT_KEYS = {"a", "b", "c", "right", "left"}
_LIMIT_KEYS = {
    "steps",
    "max_curb",
    "max_slope",
    "passable_barriers",
    "unmarked_max_lanes",
    "unmarked_max_speed",
    "min_passage",
}
_CROSSING_KINDS = ("traffic_signals", "zebra", "marked", "uncontrolled", "unknown", "unmarked")
_CROSSING_BASE = {
    "traffic_signals": 15.0, "zebra": 20.0, "marked": 25.0, "uncontrolled": 30.0, "unknown": 30.0, "unmarked": 50.0,
}  # fmt: skip
_CROSSING_FACTORS = ("sound", "vibration", "tactile_paving", "no_tactile_paving", "island", "per_lane", "fast")


class ProfileError(InputError):
    """A profile file or value is invalid; the message names the file and key."""


class UnknownProfileError(SgdError, LookupError):
    """No profile of that name."""

    code = "unknown_profile"


@dataclass(frozen=True, slots=True)
class RightKeeping:
    """The direction term c_r(φ) = 1 + a·φ·e^(−(bφ)²) + c·tanh(5φ) and the side factors."""

    a: float = 2.0
    b: float = 3.0
    c: float = 0.1
    right: float = 1.0
    left: float = 1.0


@dataclass(frozen=True, slots=True)
class HardLimits:
    """Hard limits: edges beyond them are impassable.

    ``unmarked_max_lanes`` / ``unmarked_max_speed``: an unmarked crossing (no signals, no
    markings: ``crossing=unmarked`` or a junction) of a road with more lanes or a higher
    speed limit (km/h) is impassable; None = no limit.

    ``min_passage_m``: a gap the map knows (between two posts across a way, a barrier with
    ``maxwidth``: :mod:`sgd.map.passages`) narrower than this is impassable. 1.06 m: the robot's
    0.76 m (its user walks behind it, inside its width) and 0.15 m either side; None = no limit.
    """

    steps_passable: bool = False
    max_curb_m: float | None = 0.13
    max_slope_deg: float | None = None
    passable_barriers: tuple[str, ...] = ()
    unmarked_max_lanes: float | None = None
    unmarked_max_speed: float | None = None
    min_passage_m: float | None = 1.06


@dataclass(frozen=True, slots=True)
class CrossingCosts:
    """The extra cost (metres of walking) of crossing a road, by what is mapped (docs/cities.md).

    cost = base[kind] · sound · vibration · tactile · island · (1 + per_lane·(lanes − 2)) · fast,
    each factor applying only when the crossing has it (``fast``: speed limit above 30 km/h;
    ``per_lane``: more than two lanes).
    """

    base: Mapping[str, float] = field(default_factory=lambda: dict(_CROSSING_BASE))
    sound: float = 0.5
    vibration: float = 0.8
    tactile_paving: float = 0.8
    no_tactile_paving: float = 1.2
    island: float = 0.8
    per_lane: float = 0.25
    fast: float = 1.5

    def cost(self, kind: Any) -> float:
        """The cost of one crossing (a :class:`sgd.map.sidewalks.CrossingKind`)."""
        value = self.base.get(kind.kind, self.base.get("unknown", 30.0))
        if kind.sound:
            value *= self.sound
        if kind.vibration:
            value *= self.vibration
        if kind.tactile == "yes":
            value *= self.tactile_paving
        elif kind.tactile == "no":
            value *= self.no_tactile_paving
        if kind.island:
            value *= self.island
        if kind.lanes > 2:
            value *= 1.0 + self.per_lane * (kind.lanes - 2)
        if kind.maxspeed > 30:
            value *= self.fast
        return float(value)


@dataclass(frozen=True, slots=True)
class Profile:
    """A validated user profile (see ``profiles/default.yaml`` for the meaning of each field)."""

    name: str
    description: str
    walking_speed: float
    combine: Combine
    surface: Mapping[str, float]
    surface_default: float
    highway: Mapping[str, float]
    highway_default: float
    slope: float
    hazard: float
    curb: float
    right_keeping: RightKeeping
    limits: HardLimits
    source: str = ""
    crossing: CrossingCosts = field(default_factory=CrossingCosts)

    def surface_factor(self, value: str) -> float:
        return self.surface.get(value, self.surface_default)

    def highway_factor(self, value: str) -> float:
        return self.highway.get(value, self.highway_default)

    def to_dict(self) -> dict[str, Any]:
        """The profile as the YAML mapping that would define it completely."""
        rk = self.right_keeping
        lim = self.limits
        return {
            "name": self.name,
            "description": self.description,
            "walking_speed": self.walking_speed,
            "combine": self.combine,
            "surface": {**self.surface, "default": self.surface_default},
            "highway": {**self.highway, "default": self.highway_default},
            "slope": self.slope,
            "hazard": self.hazard,
            "curb": self.curb,
            "right_keeping": {"a": rk.a, "b": rk.b, "c": rk.c, "right": rk.right, "left": rk.left},
            "limits": {
                "steps": "allowed" if lim.steps_passable else "impassable",
                "max_curb": lim.max_curb_m,
                "max_slope": lim.max_slope_deg,
                "passable_barriers": list(lim.passable_barriers),
                "unmarked_max_lanes": lim.unmarked_max_lanes,
                "unmarked_max_speed": lim.unmarked_max_speed,
                "min_passage": lim.min_passage_m,
            },
            "crossing": {
                **dict(self.crossing.base),
                **{key: getattr(self.crossing, key) for key in _CROSSING_FACTORS},
            },
        }


def direction_factor(phi: Any, rk: RightKeeping) -> Any:
    """c_r(φ) (SPEC §7), vectorised; φ in radians, positive to the left."""
    import numpy as np

    p = np.asarray(phi, dtype=np.float64)
    return 1.0 + rk.a * p * np.exp(-((rk.b * p) ** 2)) + rk.c * np.tanh(5.0 * p)


# -- validation -------------------------------------------------------------------------------


def _number(value: Any, where: str, *, positive: bool = False, allow_none: bool = False) -> float | None:
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        if isinstance(value, str):
            try:
                value = float(value)
            except ValueError:
                raise ProfileError(f"{where}: {value!r:.80} is not a number") from None
        else:
            raise ProfileError(f"{where}: {value!r:.80} is not a number")
    number = float(value)
    if not math.isfinite(number):
        raise ProfileError(f"{where}: must be a finite number, got {value!r:.80}")
    if positive and number <= 0:
        raise ProfileError(f"{where}: must be a positive number, got {value!r:.80}")
    if not positive and number < 0:
        raise ProfileError(f"{where}: must not be negative, got {value!r:.80}")
    return number


def _factors(raw: Any, where: str, allowed: tuple[str, ...], *, strict: bool) -> tuple[dict[str, float], float | None]:
    if not isinstance(raw, Mapping):
        raise ProfileError(f"{where}: expected a mapping of values to factors, got {type(raw).__name__}")
    factors: dict[str, float] = {}
    default: float | None = None
    for key, value in raw.items():
        key = str(key)
        number = _number(value, f"{where}.{key}", positive=True)
        assert number is not None
        if key == "default":
            default = number
        elif strict and key not in allowed:
            raise ProfileError(f"{where}.{key}: unknown value (allowed: {', '.join(allowed)}, default)")
        else:
            factors[key] = number
    return factors, default


def _merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    merged = copy.deepcopy(dict(base))
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = _merge(merged[key], value)
        else:
            merged[key] = copy.deepcopy(value)
    return merged


def _build(raw: Mapping[str, Any], source: str, *, strict: bool) -> Profile:
    """Validate a complete (already merged) profile mapping."""
    where = f"{source}: " if source else ""
    unknown = set(raw) - _TOP_KEYS
    if unknown:
        raise ProfileError(f"{where}{sorted(unknown)[0]}: unknown key (known: {', '.join(sorted(_TOP_KEYS))})")
    missing = [
        k
        for k in (
            "walking_speed",
            "combine",
            "surface",
            "highway",
            "slope",
            "hazard",
            "curb",
            "right_keeping",
            "limits",
        )
        if k not in raw
    ]
    if missing:
        raise ProfileError(f"{where}{missing[0]}: missing (only 'default' must define every key; it does not here)")
    name = str(raw.get("name") or "")
    if not name or any(c.isspace() for c in name):
        raise ProfileError(f"{where}name: must be a non-empty word, got {raw.get('name')!r}")
    combine = raw["combine"]
    if combine not in ("product", "sum"):
        raise ProfileError(f"{where}combine: must be 'product' or 'sum', got {combine!r}")
    surface, surface_default = _factors(raw["surface"], f"{where}surface", ALLOWED_SURFACE, strict=strict)
    highway, highway_default = _factors(raw["highway"], f"{where}highway", ALLOWED_HIGHWAY, strict=strict)
    if surface_default is None:
        raise ProfileError(f"{where}surface.default: missing (the factor for values not listed)")
    if highway_default is None:
        raise ProfileError(f"{where}highway.default: missing (the factor for values not listed)")
    rk_raw = raw["right_keeping"]
    if not isinstance(rk_raw, Mapping):
        raise ProfileError(f"{where}right_keeping: expected a mapping with a, b, c, right, left")
    bad = set(rk_raw) - _RIGHT_KEYS
    if bad:
        raise ProfileError(f"{where}right_keeping.{sorted(bad)[0]}: unknown key (known: a, b, c, right, left)")
    rk = RightKeeping(
        a=_number(rk_raw.get("a", 2.0), f"{where}right_keeping.a") or 0.0,
        b=_number(rk_raw.get("b", 3.0), f"{where}right_keeping.b") or 0.0,
        c=_number(rk_raw.get("c", 0.1), f"{where}right_keeping.c") or 0.0,
        right=_number(rk_raw.get("right", 1.0), f"{where}right_keeping.right", positive=True) or 1.0,
        left=_number(rk_raw.get("left", 1.0), f"{where}right_keeping.left", positive=True) or 1.0,
    )
    _check_direction_term(rk, where)
    lim_raw = raw["limits"]
    if not isinstance(lim_raw, Mapping):
        raise ProfileError(f"{where}limits: expected a mapping")
    bad = set(lim_raw) - _LIMIT_KEYS
    if bad:
        raise ProfileError(f"{where}limits.{sorted(bad)[0]}: unknown key (known: {', '.join(sorted(_LIMIT_KEYS))})")
    steps = lim_raw.get("steps", "impassable")
    if steps not in ("impassable", "allowed"):
        raise ProfileError(f"{where}limits.steps: must be 'impassable' or 'allowed', got {steps!r}")
    passable = lim_raw.get("passable_barriers") or []
    if not isinstance(passable, list) or not all(isinstance(v, str) for v in passable):
        raise ProfileError(f"{where}limits.passable_barriers: expected a list of barrier values")
    limits = HardLimits(
        steps_passable=steps == "allowed",
        max_curb_m=_number(lim_raw.get("max_curb"), f"{where}limits.max_curb", allow_none=True),
        max_slope_deg=_number(lim_raw.get("max_slope"), f"{where}limits.max_slope", allow_none=True),
        passable_barriers=tuple(passable),
        unmarked_max_lanes=_number(
            lim_raw.get("unmarked_max_lanes"), f"{where}limits.unmarked_max_lanes", allow_none=True
        ),
        unmarked_max_speed=_number(
            lim_raw.get("unmarked_max_speed"), f"{where}limits.unmarked_max_speed", allow_none=True
        ),
        min_passage_m=_number(lim_raw.get("min_passage", 1.06), f"{where}limits.min_passage", allow_none=True),
    )
    crossing = _crossing_costs(raw.get("crossing"), f"{where}crossing")
    speed = _number(raw["walking_speed"], f"{where}walking_speed", positive=True)
    assert speed is not None
    if speed > 3.0:
        raise ProfileError(f"{where}walking_speed: {speed} m/s is not a walking speed (at most 3 m/s)")
    return Profile(
        name=name,
        description=str(raw.get("description") or ""),
        walking_speed=speed,
        combine=combine,
        surface=surface,
        surface_default=surface_default,
        highway=highway,
        highway_default=highway_default,
        slope=_number(raw["slope"], f"{where}slope") or 0.0,
        hazard=_number(raw["hazard"], f"{where}hazard") or 0.0,
        curb=_number(raw["curb"], f"{where}curb") or 0.0,
        right_keeping=rk,
        limits=limits,
        source=source,
        crossing=crossing,
    )


def _crossing_costs(raw: Any, where: str) -> CrossingCosts:
    if raw is None:
        return CrossingCosts()
    if not isinstance(raw, Mapping):
        raise ProfileError(f"{where}: expected a mapping of crossing kinds and factors")
    known = (*_CROSSING_KINDS, *_CROSSING_FACTORS)
    bad = sorted(set(map(str, raw)) - set(known))
    if bad:
        raise ProfileError(f"{where}.{bad[0]}: unknown key (known: {', '.join(known)})")
    defaults = CrossingCosts()
    base = dict(defaults.base)
    for key in _CROSSING_KINDS:
        if key in raw:
            base[key] = _number(raw[key], f"{where}.{key}") or 0.0
    factors = {}
    for key in _CROSSING_FACTORS:
        value = raw.get(key, getattr(defaults, key))
        factors[key] = _number(value, f"{where}.{key}", positive=key != "per_lane") or 0.0
    return CrossingCosts(base=base, **factors)


def _check_direction_term(rk: RightKeeping, where: str) -> None:
    worst_phi, worst_value = _direction_minimum(rk.a, rk.b, rk.c)
    if worst_value <= 0.05:
        raise ProfileError(
            f"{where}right_keeping: a={rk.a}, b={rk.b}, c={rk.c} make the direction factor "
            f"{worst_value:.3f} at φ={worst_phi:.2f} rad; it must stay above 0.05"
        )


# Once per (a, b, c): the shipped profiles share one direction term, and the 20001-point check
# cost ≈ 2.5 ms per profile, 15 ms of every `sgd route` (six profiles).
@functools.lru_cache(maxsize=64)
def _direction_minimum(a: float, b: float, c: float) -> tuple[float, float]:
    """(φ, c_r(φ)) where the direction factor is smallest on a 20001-point grid over [−π, π]."""
    import numpy as np

    phi = np.linspace(-math.pi, math.pi, 20001)
    values = direction_factor(phi, RightKeeping(a=a, b=b, c=c))
    worst = int(np.argmin(values))
    return float(phi[worst]), float(values[worst])


# -- loading ----------------------------------------------------------------------------------


def _users_from_xml(path: Path) -> list[dict[str, Any]]:
    """The thesis's (and prototype's) ``<users>`` file as profile mappings."""
    from lxml import etree

    raw = path.read_bytes()
    check_xml_prefix(raw[:65536], str(path), root="users", what="a users file", error=ProfileXmlError)
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False)
    try:
        root = etree.fromstring(raw, parser)
    except etree.XMLSyntaxError as exc:
        raise ProfileError(f"{path}: malformed XML: {exc}") from None
    users = []
    for index, user in enumerate(root.iter("user")):
        name = user.get("name") or ("default" if index == 0 else f"user{index + 1}")
        profile: dict[str, Any] = {"name": name.strip()}
        for child in user:
            tag = child.tag
            if tag in ("surface", "way", "highway"):
                key = "highway" if tag == "way" else tag
                profile[key] = {grand.tag: grand.text for grand in child}
            elif tag == "angle":
                profile["right_keeping"] = {grand.tag: grand.text for grand in child}
            elif tag in ("slope", "hazard"):
                profile[tag] = child.text
            elif tag == "default":
                # a user-level <default>: the factor for anything unlisted
                profile.setdefault("surface", {})["default"] = child.text
                profile.setdefault("highway", {})["default"] = child.text
        users.append(profile)
    return users


class ProfileXmlError(OsmParseError, ProfileError):
    """A users XML file is unsafe or malformed."""


@dataclass
class ProfileSet:
    """Profiles by name; ``default`` is always present."""

    profiles: dict[str, Profile] = field(default_factory=dict)

    def __iter__(self) -> Iterator[Profile]:
        return iter(self.profiles.values())

    def __len__(self) -> int:
        return len(self.profiles)

    def names(self) -> list[str]:
        return list(self.profiles)

    def get(self, name: str | None) -> Profile:
        """The profile of that name (None or "" → default)."""
        key = (name or "default").strip()
        try:
            return self.profiles[key]
        except KeyError:
            raise UnknownProfileError(
                f"profile: no profile named {key!r} (known: {', '.join(self.profiles)})"
            ) from None


def _builtin_directory() -> Path:
    return Path(str(files("sgd.builtin_profiles")))


def _is_builtin(path: Path) -> bool:
    return path.parent == _builtin_directory()


def _read_builtin_yaml(path: Path) -> object:
    """A profile file shipped with sgd, parsed by libyaml's C parser when PyYAML has it.

    The shipped files are sgd's own, so the hardened pure-Python reader (:func:`load_yaml`,
    for the user's files) is not needed; the C parser gives the same data (tests/test_profiles.py)
    in a tenth of the time, which every ``sgd route`` pays.
    """
    import yaml

    loader = getattr(yaml, "CSafeLoader", None)
    if loader is None:
        return read_yaml_file(path, error=ProfileError)
    return yaml.load(path.read_text(encoding="utf-8"), Loader=loader)


def _raw_profiles(path: Path) -> list[tuple[dict[str, Any], str, bool]]:
    """(mapping, source, strict) per profile in a file or directory."""
    if path.is_dir():
        found = sorted(p for p in path.iterdir() if p.suffix.lower() in (".yaml", ".yml", ".xml"))
        if not found:
            raise ProfileError(f"{path}: no profile files (.yaml or .xml) in this directory")
        out = []
        for p in found:
            out.extend(_raw_profiles(p))
        return out
    if not path.is_file():
        raise NotFoundError(f"{path}: no such file or directory")
    if path.suffix.lower() == ".xml":
        return [(user, f"{path} (user {user['name']})", False) for user in _users_from_xml(path)]
    raw = _read_builtin_yaml(path) if _is_builtin(path) else read_yaml_file(path, error=ProfileError)
    items = raw if isinstance(raw, list) else [raw]
    out = []
    for item in items:
        if not isinstance(item, Mapping):
            raise ProfileError(f"{path}: a profile must be a mapping of keys to values")
        out.append((dict(item), str(path), True))
    return out


def load_profiles(*sources: str | os.PathLike[str], base: ProfileSet | None = None) -> ProfileSet:
    """Load profiles from YAML files, directories of them, or a thesis ``users`` XML file.

    Parameters
    ----------
    sources
        Files or directories, later ones overriding earlier ones of the same name.
    base
        Profiles to start from (default: the built-in ones); its ``default`` is inherited
        unless the sources define their own.

    Raises
    ------
    ProfileError
        A file is unreadable or a profile invalid (the message names file and key).
    """
    raws: list[tuple[dict[str, Any], str, bool]] = []
    for source in sources:
        raws.extend(_raw_profiles(Path(source)))
    return _profile_set(raws, base)


def _profile_set(raws: list[tuple[dict[str, Any], str, bool]], base: ProfileSet | None) -> ProfileSet:
    result = ProfileSet(dict(base.profiles) if base is not None else {})
    defaults = [r for r in raws if str(r[0].get("name", "")).strip() == "default"]
    for raw, source, strict in defaults:
        if raw.get("inherits"):
            raise ProfileError(f"{source}: inherits: the default profile inherits from nothing")
        base_default = result.profiles.get("default")
        merged = _merge(base_default.to_dict(), raw) if (base_default is not None and not strict) else raw
        result.profiles["default"] = _build(merged, source, strict=strict)
    if "default" not in result.profiles:
        raise ProfileError("profiles: no 'default' profile (it must define every key)")
    for raw, source, strict in raws:
        name = str(raw.get("name", "")).strip()
        if name == "default":
            continue
        parent_name = str(raw.get("inherits") or "default")
        parent = result.profiles.get(parent_name)
        if parent is None:
            raise ProfileError(f"{source}: inherits: no profile named {parent_name!r}")
        body = {k: v for k, v in raw.items() if k != "inherits"}
        result.profiles[name] = _build(_merge(parent.to_dict(), body), source, strict=strict)
    return result


def builtin_profiles() -> ProfileSet:
    """The profiles shipped with sgd (``profiles/`` in the source tree)."""
    return _profile_set(_builtin_raws(_builtin_directory()), ProfileSet())


#: The shipped profile files parsed once, beside them (``profiles/builtin.json``): reading JSON
#: spares every ``sgd route`` the import of PyYAML. Used only while the hashes of the YAML files
#: it records match the files (an edited profile is read from its YAML, and
#: tests/test_profiles.py says to regenerate the snapshot with :func:`write_builtin_snapshot`).
BUILTIN_SNAPSHOT = "builtin.json"


def _builtin_files(directory: Path) -> list[Path]:
    return sorted(p for p in directory.iterdir() if p.suffix.lower() in (".yaml", ".yml", ".xml"))


def _file_hashes(paths: list[Path]) -> dict[str, str]:
    return {p.name: hashlib.blake2b(p.read_bytes(), digest_size=16).hexdigest() for p in paths}


def builtin_snapshot(directory: Path | None = None) -> dict[str, Any]:
    """The snapshot of the shipped profiles: the YAML files' hashes and their parsed content."""
    directory = directory if directory is not None else _builtin_directory()
    paths = _builtin_files(directory)
    return {
        "sources": _file_hashes(paths),
        "profiles": {p.name: [raw for raw, _, _ in _raw_profiles(p)] for p in paths},
    }


def write_builtin_snapshot(directory: Path | None = None) -> Path:
    """Regenerate ``builtin.json`` beside the shipped profiles (after editing one)."""
    directory = directory if directory is not None else _builtin_directory()
    target = directory / BUILTIN_SNAPSHOT
    target.write_text(json.dumps(builtin_snapshot(directory), indent=1, sort_keys=True) + "\n", encoding="utf-8")
    return target


def _builtin_raws(directory: Path) -> list[tuple[dict[str, Any], str, bool]]:
    paths = _builtin_files(directory)
    try:
        snapshot = json.loads((directory / BUILTIN_SNAPSHOT).read_text(encoding="utf-8"))
        if snapshot.get("sources") == _file_hashes(paths):
            return [(dict(raw), str(p), True) for p in paths for raw in snapshot["profiles"][p.name]]
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        pass  # no or a broken snapshot: the YAML files themselves
    raws: list[tuple[dict[str, Any], str, bool]] = []
    for p in paths:
        raws.extend(_raw_profiles(p))
    return raws
