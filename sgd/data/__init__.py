"""Data shipped with sgd: the embedded default operating area (Lohmühlenpark, Hamburg).

Map data © OpenStreetMap contributors, available under the Open Database Licence
(ODbL 1.0, https://opendatacommons.org/licenses/odbl/); see README.md beside this file.
"""

from __future__ import annotations

from importlib.resources import as_file, files
from pathlib import Path

__all__ = ["DEFAULT_AREA_NAME", "data_path", "default_area_osm"]

#: Name of the embedded default area.
DEFAULT_AREA_NAME = "lohmuehlenpark"


def data_path(name: str) -> Path:
    """The path of a file shipped in ``sgd/data`` (installed packages are plain directories)."""
    resource = files(__name__) / name
    with as_file(resource) as path:
        return Path(path)


def default_area_osm() -> Path:
    """The real OSM extract of the test area, as the original project used it."""
    return data_path(f"{DEFAULT_AREA_NAME}.osm")
