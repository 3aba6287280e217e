"""sgd_cli.coercion: plain option values converted without pydantic give what typer's pydantic
adapter gives — the same value of the same type, or the same error word for word — on every
parameter of every command (and sgd's own), for the values a user types and some they should not."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import typer
from sgd_cli.coercion import PlainRuntimeParam, plain_converter
from sgd_cli.main import COMMANDS, app, load_command
from typer._click import Context
from typer._coercion import build_runtime_param
from typer._typing import is_literal_type, literal_values

TEXTS = ["", "abc", " a b ", "-", "Berliner Tor 21", "ü", "None"]
INTS = [0, 3, -1, True, 2.0, "0", "7", "007", "-3", "+3", " 4", "4 ", "1_000", "1e3", "abc", "", "65535", "65536"]
INTS += ["-0", "1.5", "１２"]
FLOATS = [5.0, 5, 0, -1.0, True, "5", "5.0", "0.001", "0.0001", "0.01", "-1", "1e-3", "inf", "nan", ".5", "5.", "1_0"]
FLOATS += ["abc", "", " 2", "00.5", "123456789012345.5", "-0", "-0.0", "0.1", "２.５"]
PATHS = ["", "a.osm", " x ", "-", "~/map.npz", "/nonexistent/x.nav", ".", "dir/", Path("p.yaml")]


def _all_parameters() -> list[tuple[str, Any, Any]]:
    """(where, command, parameter) of every parameter, with each command's -h/--help option."""
    found: list[tuple[str, Any, Any]] = []

    def walk(command: Any, where: str) -> None:
        ctx = Context(command, info_name=where, help_option_names=["-h", "--help"])
        for param in command.get_params(ctx):
            found.append((f"{where} {param.name}", command, param))
        for name, sub in getattr(command, "commands", {}).items():
            walk(sub, f"{where} {name}")

    for name in COMMANDS:
        walk(load_command(name), f"sgd {name}")
    walk(typer.main.get_command(app), "sgd")
    return found


PARAMETERS = _all_parameters()


def _kind(param: Any) -> tuple[Any, ...]:
    """What a conversion depends on: parameters of one kind convert alike."""
    info = param.type_descriptor.parameter_info
    return (repr(param.type_descriptor.annotation), info.min, info.max, info.clamp, info.case_sensitive, param.nargs)


KINDS = list({_kind(param): (where, command, param) for where, command, param in PARAMETERS}.values())


def _samples(annotation: Any) -> list[Any]:
    item = annotation.__args__[0] if getattr(annotation, "__origin__", None) is list else annotation
    if is_literal_type(item):
        values: list[Any] = [*literal_values(item), "TEXT", "xml", "", " json"]
    elif item is bool:
        values = [True, False, "true", "", 1]
    else:
        by_type: dict[Any, list[Any]] = {int: INTS, float: FLOATS, str: TEXTS, Path: PATHS}
        values = by_type[item]
    if item is not annotation:  # a list: several, one, none
        return [tuple(values[:3]), (values[-1],), (), [values[1]]]
    return values


def _outcome(runtime: Any, value: Any, param: Any, ctx: Any) -> tuple[Any, ...]:
    try:
        result = runtime.coerce(value, param=param, ctx=ctx)
    except Exception as exc:
        return ("error", type(exc), str(exc))
    # repr: nan is nan; the types of a list's items too
    return ("value", type(result), repr(result), [type(one) for one in result] if isinstance(result, list) else None)


def test_every_parameter_of_sgd_has_a_plain_converter() -> None:
    assert len(PARAMETERS) > 100
    missing = [where for where, _, param in PARAMETERS if plain_converter(param.type_descriptor) is None]
    assert not missing


@pytest.mark.parametrize(("where", "command", "param"), KINDS, ids=[where for where, _, _ in KINDS])
def test_plain_conversion_is_typers_conversion(where: str, command: Any, param: Any) -> None:
    descriptor = param.type_descriptor
    convert = plain_converter(descriptor)
    assert convert is not None
    plain = PlainRuntimeParam(
        parameter_info=descriptor.parameter_info,
        annotation=descriptor.annotation,
        descriptor=descriptor,
        convert=convert,
    )
    typers = build_runtime_param(descriptor)
    ctx = Context(command, info_name=where.split()[-1])
    for value in [None, *_samples(descriptor.annotation)]:
        assert _outcome(plain, value, param, ctx) == _outcome(typers, value, param, ctx), (where, value)


def test_plain_values_take_the_plain_path() -> None:
    """The values the README's route and the defaults pass never reach pydantic."""
    plain_hits = 0
    for _, command, param in PARAMETERS:
        convert = plain_converter(param.type_descriptor)
        assert convert is not None
        ctx = Context(command)
        default = param.default
        if default is not None and not (param.multiple or param.nargs == -1):
            convert(default, param, ctx)  # raises if the default would go to pydantic
            plain_hits += 1
    assert plain_hits > 50
    route = load_command("route")
    ctx = Context(route)
    values = {"dest": "Berliner Tor 21", "start": "53.5537574,10.0240248", "max_snap": "2.5", "format": "gpx"}
    by_name = {p.name: p for p in route.params}
    for name, text in values.items():
        plain_converter(by_name[name].type_descriptor)(text, by_name[name], ctx)  # type: ignore[misc]
