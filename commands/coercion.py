"""Option values converted without pydantic when the value is plain, so a command starts faster.

typer (0.29) converts every command-line value through a pydantic ``TypeAdapter``: the first
value of a run imports pydantic and builds one adapter per parameter. For ``sgd route`` on the
embedded park that was ≈ 150 ms of the 0.65 s CPU the whole command took (``python -X
importtime`` and ``time.process_time`` around typer's parsing, loaded 2-core machine; see
docs/performance.md). The options of sgd are plain: ``str``, ``bool``, ``int`` (counts,
bounds), ``float`` (lower bounds), ``Path``, ``Literal`` choices and lists of these.

:func:`install_plain_coercion` gives each such parameter a converter that handles the plain
values the way typer's adapter would (typer's own choice and path functions, the same bounds)
and hands everything else — a value it is not sure of, a value out of bounds, a wrong choice —
to typer's pydantic adapter, built then. So a correct command line never imports pydantic, and
a wrong one gets typer's error word for word (tests/test_cli_coercion.py compares the two on
every parameter of every command). :func:`install_plain_coercion` (called by ``sgd_cli.main``)
puts the converters in place.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, get_args, get_origin

from typer._coercion import RuntimeParam, TypeDescriptor, build_runtime_param
from typer._param_types import coerce_cli_choice, coerce_cli_path
from typer._typing import is_literal_type, literal_values
from typer.core import _TyperParameter

__all__ = ["install_plain_coercion", "plain_converter"]

#: A converter: (value, parameter, context) → the converted value; raises when it is not sure.
Converter = Callable[[Any, Any, Any], Any]

# Numbers written the way every reader parses them alike (no '_', exponent, blanks, 'inf' …):
# anything else goes to pydantic, which then decides as before.
_PLAIN_INT = re.compile(r"-?(?:0|[1-9][0-9]{0,17})")
_PLAIN_FLOAT = re.compile(r"-?[0-9]{1,15}(?:\.[0-9]{1,15})?")


class _NotPlain(Exception):
    """The value is not one the plain converter is sure of: typer's adapter decides."""


@dataclass(frozen=True)
class PlainRuntimeParam(RuntimeParam):
    """typer's runtime conversion of one parameter, plain values first (see the module docstring)."""

    descriptor: TypeDescriptor
    convert: Converter

    def _coerce_value(self, value: Any, param: Any, ctx: Any) -> Any:
        try:
            return self.convert(value, param, ctx)
        except Exception:
            # Not plain, or wrong: typer's own (pydantic) conversion answers, or words the error.
            return build_runtime_param(self.descriptor)._coerce_value(value, param=param, ctx=ctx)


def _within(number: float, low: float | None, high: float | None) -> float:
    if (low is not None and number < low) or (high is not None and number > high):
        raise _NotPlain(number)
    return number


def _int_converter(low: float | None, high: float | None) -> Converter:
    def convert(value: Any, param: Any, ctx: Any) -> Any:
        if type(value) is str and _PLAIN_INT.fullmatch(value):
            value = int(value)
        if type(value) is not int:
            raise _NotPlain(value)
        return _within(value, low, high)

    return convert


def _float_converter(low: float | None, high: float | None) -> Converter:
    def convert(value: Any, param: Any, ctx: Any) -> Any:
        if (type(value) is str and _PLAIN_FLOAT.fullmatch(value)) or type(value) is int:
            value = float(value)
        if type(value) is not float:
            raise _NotPlain(value)
        return _within(value, low, high)

    return convert


def _str(value: Any, param: Any, ctx: Any) -> Any:
    if type(value) is not str:
        raise _NotPlain(value)
    return value


def _bool(value: Any, param: Any, ctx: Any) -> Any:
    if type(value) is not bool:
        raise _NotPlain(value)
    return value


def _choice_converter(choices: tuple[Any, ...], case_sensitive: bool) -> Converter:
    def convert(value: Any, param: Any, ctx: Any) -> Any:
        return coerce_cli_choice(value, choices=choices, case_sensitive=case_sensitive, ctx=ctx)

    return convert


def _path_converter(descriptor: TypeDescriptor) -> Converter:
    info = descriptor.parameter_info

    def convert(value: Any, param: Any, ctx: Any) -> Any:
        # typer turns a text into a Path with pydantic, then checks it; a Path it checks as it is
        if type(value) is str and value:
            value = Path(value)
        if not isinstance(value, Path):
            raise _NotPlain(value)
        return coerce_cli_path(value, info, path_type=Path, param=param, ctx=ctx)

    return convert


def _list_converter(item: Converter) -> Converter:
    def convert(value: Any, param: Any, ctx: Any) -> Any:
        if not isinstance(value, list | tuple):
            value = [value]
        return [item(one, param, ctx) for one in value]

    return convert


def _leaf_converter(annotation: Any, descriptor: TypeDescriptor) -> Converter | None:
    info = descriptor.parameter_info
    if info.parser is not None or descriptor.file_annotation is not None:
        return None
    if is_literal_type(annotation):
        values = literal_values(annotation)
        return _choice_converter(values, info.case_sensitive) if all(type(v) is str for v in values) else None
    if get_origin(annotation) is not None:
        return None
    if annotation is bool:
        return _bool
    if annotation is int:
        return _int_converter(info.min, info.max) if not info.clamp else None
    if annotation is float:
        return _float_converter(info.min, info.max) if not info.clamp else None
    if annotation is str:
        return _str
    if annotation is Path and info.path_type is None:
        return _path_converter(descriptor)
    return None


def plain_converter(descriptor: TypeDescriptor) -> Converter | None:
    """The plain converter of a parameter typer describes so, or None (typer's adapter alone)."""
    annotation = descriptor.annotation
    if get_origin(annotation) is list:
        (item_type,) = get_args(annotation)
        item = _leaf_converter(item_type, descriptor)
        return None if item is None else _list_converter(item)
    return _leaf_converter(annotation, descriptor)


def _plain_first_runtime_param(param: _TyperParameter) -> RuntimeParam:
    if param._runtime_param is None:
        descriptor = param.type_descriptor
        convert = plain_converter(descriptor)
        if convert is None:
            param._runtime_param = build_runtime_param(descriptor)
        else:
            param._runtime_param = PlainRuntimeParam(
                parameter_info=descriptor.parameter_info,
                annotation=descriptor.annotation,
                descriptor=descriptor,
                convert=convert,
            )
    return param._runtime_param


def install_plain_coercion() -> None:
    """Convert plain values without pydantic in every typer parameter of this process.

    typer builds a parameter's conversion when its first value arrives
    (``_TyperParameter.get_runtime_param``, typer 0.29, pinned in pyproject.toml); this puts
    :class:`PlainRuntimeParam` there instead, for the parameters :func:`plain_converter` knows.
    One hook on the class, not one per parameter: typer makes the ``-h/--help`` option of a
    command only while it parses, and the subcommands of a group on demand.
    """
    _TyperParameter.get_runtime_param = _plain_first_runtime_param  # type: ignore[method-assign,assignment]
