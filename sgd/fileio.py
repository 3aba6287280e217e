"""Opening inputs and writing outputs safely.

- ``"-"`` means stdin (for inputs) or stdout (for outputs).
- Compressed inputs are recognised by their first bytes, not only their name.
- Outputs are written to a temporary file beside the target and renamed into
  place only when complete, so a failed command never leaves a partial file.
"""

from __future__ import annotations

import bz2
import contextlib
import gzip
import io
import json
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO, Literal

from sgd.errors import InputError, NotFoundError
from sgd.inputlimits import LimitedReader, current_limits

__all__ = [
    "Compression",
    "CountingReader",
    "PathLike",
    "atomic_output",
    "atomic_outputs",
    "complete_pending_outputs",
    "display_name",
    "open_binary_input",
    "remove_stale_parts",
    "sniff_compression",
]

PathLike = str | os.PathLike[str]
Compression = Literal["gzip", "bzip2", "none"]

_GZIP_MAGIC = b"\x1f\x8b"
_BZIP2_MAGIC = b"BZh"


def display_name(source: PathLike | BinaryIO) -> str:
    """A short name of an input for messages (``<stdin>`` for ``-``)."""
    if isinstance(source, (str, os.PathLike)):
        text = os.fspath(source)
        return "<stdin>" if text == "-" else text
    name = getattr(source, "name", None)
    return name if isinstance(name, str) else "<stream>"


def sniff_compression(head: bytes) -> Compression:
    """Which compression the first bytes of a stream show."""
    if head.startswith(_GZIP_MAGIC):
        return "gzip"
    if head.startswith(_BZIP2_MAGIC):
        return "bzip2"
    return "none"


class CountingReader(io.RawIOBase):
    """A read-only wrapper that counts the bytes read (for progress by file position)."""

    def __init__(self, raw: BinaryIO) -> None:
        super().__init__()
        self._raw = raw
        self.count = 0

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: memoryview) -> int:  # type: ignore[override]
        data = self._raw.read(len(buffer))
        n = len(data)
        buffer[:n] = data
        self.count += n
        return n

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._raw.close()
        super().close()


@contextlib.contextmanager
def open_binary_input(source: PathLike | BinaryIO) -> Iterator[tuple[BinaryIO, CountingReader, int | None]]:
    """Open a file, ``-`` (stdin) or a binary stream, decompressing gzip/bzip2 transparently.

    Yields
    ------
    (stream, counter, size)
        ``stream`` gives the decompressed bytes; ``counter.count`` is the number of
        *compressed* bytes consumed so far and ``size`` the compressed size when known
        (both for progress reporting).

    Raises
    ------
    NotFoundError
        The file does not exist.
    InputError
        The path is a directory or cannot be read.
    """
    close_raw = False
    size: int | None = None
    if isinstance(source, (str, os.PathLike)):
        if str(source) == "-":
            raw: BinaryIO = sys.stdin.buffer
        else:
            path = Path(source)
            if not path.exists():
                raise NotFoundError(f"{path}: no such file")
            if path.is_dir():
                raise InputError(f"{path}: is a directory, not a file")
            try:
                raw = open(path, "rb")  # noqa: SIM115 - closed below
            except OSError as exc:
                raise InputError(f"{path}: cannot open: {exc.strerror}") from exc
            close_raw = True
            size = path.stat().st_size or None
    else:
        raw = source
    counter = CountingReader(raw)
    buffered = io.BufferedReader(counter, buffer_size=1 << 16)
    try:
        head = buffered.peek(4)[:4]
        compression = sniff_compression(head)
        stream: BinaryIO
        if compression in ("gzip", "bzip2"):
            inner: BinaryIO
            if compression == "gzip":
                inner = gzip.GzipFile(fileobj=buffered, mode="rb")  # type: ignore[assignment]
            else:
                inner = bz2.BZ2File(buffered, mode="rb")  # type: ignore[assignment]
            # a compression bomb stops at the limit (sgd.inputlimits), not at the end of memory
            limited = LimitedReader(inner, limit=current_limits().max_decompressed_bytes, name=display_name(source))
            stream = io.BufferedReader(limited, buffer_size=1 << 16)  # type: ignore[assignment]
        else:
            stream = buffered  # type: ignore[assignment]
        yield stream, counter, size
    finally:
        if close_raw:
            raw.close()


@contextlib.contextmanager
def atomic_output(target: PathLike | None) -> Iterator[BinaryIO]:
    """Write to ``target`` all-or-nothing.

    ``None`` or ``"-"`` writes to stdout directly. Otherwise the data goes to a
    temporary file in the target's directory, which is renamed over the target
    only when the ``with`` block finishes without an exception; on an exception
    the temporary file is removed and the target is left as it was.
    """
    if target is None or str(target) == "-":
        out = sys.stdout.buffer
        yield out
        out.flush()
        return
    path = Path(target)
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise NotFoundError(f"{path}: directory {directory} does not exist")
    remove_stale_parts(path)
    # the writer's pid is in the name, so a later run can tell a killed writer's leftovers
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".part", dir=directory)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as handle:
            yield handle  # type: ignore[misc]
            handle.flush()
            os.fsync(handle.fileno())
        # mkstemp creates 0600; give the file the usual permissions of a new file.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


def remove_stale_parts(target: PathLike) -> list[Path]:
    """Remove the ``.part`` files that killed writers of ``target`` left (their process is gone).

    A writer names its temporary file ``.NAME.PID.XXXX.part``; one whose PID no longer runs
    was killed before it could rename or remove it (SIGKILL, a power cut). Returns what was
    removed.
    """
    path = Path(target)
    directory = path.parent if str(path.parent) else Path(".")
    removed: list[Path] = []
    prefix = f".{path.name}."
    with contextlib.suppress(OSError):
        for entry in os.scandir(directory):
            name = entry.name
            if not (name.startswith(prefix) and name.endswith(".part")):
                continue
            pid_text = name[len(prefix) :].split(".", 1)[0]
            if not pid_text.isdigit() or (int(pid_text) != os.getpid() and _pid_alive(int(pid_text))):
                continue
            if int(pid_text) == os.getpid():
                continue  # ours: a write in progress in this process
            with contextlib.suppress(OSError):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
    return removed


_COMMIT_SUFFIX = ".sgd-commit"


@contextlib.contextmanager
def atomic_outputs(targets: list[Path]) -> Iterator[list[Path]]:
    """Write several files that belong together so that a kill leaves all old or all new.

    Yields one temporary path per target (in the targets' directories) to be written
    completely (e.g. with :func:`atomic_output`). Then a manifest listing the renames is
    made durable, the files are renamed into place and the manifest is removed. A process
    killed between the renames leaves the manifest; :func:`complete_pending_outputs`, which
    every reader of such files and the next writer call first, finishes the renames — so
    a reader never sees a new file beside an old one.
    """
    if not targets:
        yield []
        return
    for target in targets:
        complete_pending_outputs(target)
        remove_stale_parts(target)
    parts = [t.with_name(f".{t.name}.{os.getpid()}.group.part") for t in targets]
    manifest = targets[0].with_name(f".{targets[0].name}{_COMMIT_SUFFIX}")
    try:
        yield parts
        with atomic_output(manifest) as out:
            out.write(json.dumps([[str(p), str(t)] for p, t in zip(parts, targets, strict=True)]).encode("utf-8"))
        _finish_commit(manifest)
    except BaseException:
        for part in parts:
            with contextlib.suppress(FileNotFoundError):
                part.unlink()
        raise


def _finish_commit(manifest: Path) -> None:
    try:
        renames = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        with contextlib.suppress(OSError):
            manifest.unlink()
        return
    for part, target in renames:
        if os.path.exists(part):
            os.replace(part, target)
    with contextlib.suppress(OSError):
        fd = os.open(manifest.parent, os.O_RDONLY)
        try:
            os.fsync(fd)  # the renames are durable before the manifest goes
        finally:
            os.close(fd)
    with contextlib.suppress(OSError):
        manifest.unlink()


def complete_pending_outputs(path: PathLike) -> None:
    """Finish the renames of a group write (:func:`atomic_outputs`) that a kill interrupted.

    Looks for a manifest beside ``path`` naming ``path``; cheap when there is none (one
    directory scan of names).
    """
    file = Path(path)
    directory = file.parent if str(file.parent) else Path(".")
    with contextlib.suppress(OSError):
        for entry in os.scandir(directory):
            if entry.name.endswith(_COMMIT_SUFFIX) and entry.name.startswith("."):
                manifest = Path(entry.path)
                try:
                    names = [Path(t).name for _, t in json.loads(manifest.read_text(encoding="utf-8"))]
                except (OSError, ValueError, TypeError):
                    continue
                if file.name in names:
                    _finish_commit(manifest)


def yaml_error_text(exc: Exception) -> str:
    """A YAML parser error in one line: ``line 2, column 5: expected ',' or ']'``."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    if mark is not None:
        return f"line {mark.line + 1}, column {mark.column + 1}: {problem}"
    return " ".join(str(exc).split())


def read_text_file(path: PathLike, *, error: type[InputError] = InputError) -> str:
    """A UTF-8 text file's content (a BOM is dropped).

    Raises
    ------
    NotFoundError
        No such file.
    error
        The bytes are not UTF-8 (the message names the file, the reason and the byte).
    """
    file = Path(path)
    if not file.is_file():
        raise NotFoundError(f"{file}: no such file")
    try:
        return file.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{file}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None


def load_yaml(text: str, *, source: str, error: type[InputError] = InputError) -> object:
    """Parse YAML safely: plain data only (``SafeLoader``), no aliases, bounded depth.

    Aliases (``*name``) are refused, which makes "billion laughs" files harmless (no sgd file
    needs them); nesting is bounded (``SGD_MAX_YAML_DEPTH``, default 64); every scalar that
    becomes a number or a date is checked before it is built, so a day that does not exist
    (``2026-06-31``) or an integer of 400 digits is one line naming the file, the key and the
    problem, never a traceback nor the value expanded.

    Raises
    ------
    error
        Not valid YAML, an alias, too deep, or a number or date that cannot be read; the
        message is one line: ``FILE: KEY (line L): problem``.
    """
    import yaml

    try:
        loader = _bounded_loader(yaml)(text)  # the reader checks the characters here already
    except yaml.YAMLError as exc:
        raise error(f"{source}: not valid YAML: {yaml_error_text(exc)}") from None
    except UnicodeEncodeError as exc:  # libyaml reads UTF-8: a lone surrogate cannot be one
        raise error(f"{source}: not valid YAML: {exc.reason} at character {exc.start}") from None
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_scalars(yaml, loader, node, "", error, source)
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        raise error(f"{source}: not valid YAML: {_nesting_text(yaml_error_text(exc))}") from None
    except InputError:
        raise
    except (ValueError, OverflowError, TypeError, RecursionError) as exc:  # a constructor the check missed
        raise error(f"{source}: not valid YAML: {type(exc).__name__}: {str(exc)[:120]}") from None
    finally:
        loader.dispose()


#: The longest integer a YAML file may hold (more digits than any sgd setting needs; int() of
#: thousands of digits is slow, and beyond 308 digits float() overflows).
_MAX_YAML_INT_DIGITS = 30


def _nesting_text(text: str) -> str:
    """libyaml's depth error in sgd's words (libyaml's parser runs only below its own limit)."""
    return text.replace("exceeded maximum nesting depth", _nesting_problem(current_limits().max_yaml_depth))


def _nesting_problem(max_depth: int) -> str:
    return f"nested deeper than {max_depth} levels (max_yaml_depth; raise it with $SGD_MAX_YAML_DEPTH)"


#: libyaml's own nesting limit (``exceeded maximum nesting depth``).
_LIBYAML_MAX_DEPTH = 1000


def _bounded_loader(yaml: Any) -> Any:
    """A ``SafeLoader`` that refuses aliases and nesting beyond the depth limit."""
    max_depth = current_limits().max_yaml_depth
    # libyaml's parser (when PyYAML has it) reads ten times faster than the pure-Python one;
    # its events still go through Python's Composer, which is where aliases and depth are checked
    # events still go through Python's Composer, which is where aliases and depth are checked;
    # libyaml stops at 1,000 levels itself, so a higher limit takes the pure-Python parser
    parser = getattr(getattr(yaml, "cyaml", None), "CParser", None) if yaml.__with_libyaml__ else None
    if max_depth >= _LIBYAML_MAX_DEPTH:
        parser = None
    bases = (
        (yaml.SafeLoader,)
        if parser is None
        else (yaml.composer.Composer, parser, yaml.constructor.SafeConstructor, yaml.resolver.Resolver)
    )

    class BoundedLoader(*bases):  # type: ignore[misc]
        _depth = 0

        def __init__(self, stream: str) -> None:
            if parser is None:
                yaml.SafeLoader.__init__(self, stream)
                return
            parser.__init__(self, stream)
            yaml.composer.Composer.__init__(self)
            yaml.constructor.SafeConstructor.__init__(self)
            yaml.resolver.Resolver.__init__(self)

        def compose_node(self, parent: Any, index: Any) -> Any:
            if self.check_event(yaml.AliasEvent):
                event = self.peek_event()
                raise yaml.composer.ComposerError(
                    None, None, "aliases (*name) are not allowed in sgd files", event.start_mark
                )
            self._depth += 1
            if self._depth > max_depth:
                event = self.peek_event()
                raise yaml.composer.ComposerError(
                    None,
                    None,
                    _nesting_problem(max_depth),
                    event.start_mark,
                )
            try:
                return super().compose_node(parent, index)
            finally:
                self._depth -= 1

    return BoundedLoader


def _check_scalars(yaml: Any, loader: Any, node: Any, path: str, error: type[InputError], source: str) -> None:
    """Build every number and date once before the document is built, naming the key of a bad one."""
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            key = str(key_node.value)[:60] if isinstance(key_node, yaml.ScalarNode) else "?"
            _check_scalars(yaml, loader, key_node, path, error, source)
            _check_scalars(yaml, loader, value_node, f"{path}.{key}" if path else key, error, source)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _check_scalars(yaml, loader, item, f"{path}[{i}]", error, source)
    elif isinstance(node, yaml.ScalarNode):
        tag = node.tag.rsplit(":", 1)[-1]
        if tag not in ("int", "float", "timestamp"):
            return
        where = f"{source}: {path or 'the document'} (line {node.start_mark.line + 1})"
        shown = repr(node.value) if len(node.value) <= 40 else repr(node.value[:40]) + "…"
        if tag == "int" and len(node.value.lstrip("+-").replace("_", "")) > _MAX_YAML_INT_DIGITS:
            raise error(f"{where}: the number {shown} has more than {_MAX_YAML_INT_DIGITS} digits")
        try:
            loader.construct_object(node)
        except (ValueError, OverflowError) as exc:
            what = "a date or time" if tag == "timestamp" else "a number"
            raise error(f"{where}: {shown} is not {what} ({str(exc)[:80]})") from None


def read_yaml_file(path: PathLike, *, error: type[InputError] = InputError) -> object:
    """:func:`read_text_file` then :func:`load_yaml`."""
    return load_yaml(read_text_file(path, error=error), source=str(path), error=error)
