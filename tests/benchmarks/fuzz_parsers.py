"""A million fuzzed inputs per parser, on demand (issue 20).

Run: ``python tests/benchmarks/fuzz_parsers.py [--inputs 1000000] [--only NAME ...] [--seed 1]
[--jobs N] [--out fuzz-failures]``; ``--replay FILE ...`` runs saved inputs again (the parser
is named by the file name) and prints what escapes, with its traceback.

Every parser of ``tests/helpers/fuzz.py`` (OSM XML, PBF, .nav, .adr, users XML, the YAML files,
the server protocol, every device codec) gets ``--inputs`` inputs: seeded byte-level mutations
of its seed corpus (bit flips, interesting bytes and tokens, interesting integers, cuts and
truncations, repeated chunks, splices of two seeds; see ``helpers.fuzz.mutate``) and, every
tenth, random bytes. An input passes when the parser returns or raises a one-line SgdError
(a device codec must not raise at all); log records are formatted (a record that cannot be
formatted escapes like any exception) and dropped. Reported per parser: inputs, inputs/s (CPU
seconds of the workers, so a busy machine does not halve it), escaped exceptions; the first
input of each exception type is saved as ``OUT/PARSER-TYPE-N.bin``. Exit status 1 when
anything escaped. The inputs are split over ``--jobs`` processes (default 1: in-process, each
job has its own seeded stream, so a run is reproducible for a given ``--jobs``).
"""

from __future__ import annotations

import argparse
import logging
import multiprocessing
import os
import pickle
import random
import sys
import time
import traceback
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tests.helpers.fuzz import Target, check, mutate, targets

_TARGETS: dict[str, Target] = {}


class _FormatAndDrop(logging.Handler):
    """Formats every record (so a bad log call surfaces) and keeps nothing."""

    def emit(self, record: logging.LogRecord) -> None:
        record.getMessage()  # Handler.handle calls emit unguarded: what this raises escapes


def _quiet_logging() -> None:
    root = logging.getLogger()
    root.handlers[:] = [_FormatAndDrop()]
    root.setLevel(logging.DEBUG)


def _target(name: str) -> Target:
    if not _TARGETS:
        _TARGETS.update((t.name, t) for t in targets())
    return _TARGETS[name]


#: Inputs per child process for the parsers that leak a descriptor per bad input (libosmium):
#: the run would otherwise end in "too many open files" after a few ten thousand inputs.
_CHILD_BATCH = 5_000
_PROGRESS_EVERY = 50_000


def fuzz(job: tuple[str, int, int, int]) -> tuple[str, int, float, Counter[str], dict[str, bytes]]:
    """Run ``count`` inputs of one parser; what escaped, by type, with the first input of each."""
    name, seed, part, count = job
    _quiet_logging()
    target = _target(name)
    rng = random.Random(f"{seed}:{name}:{part}")
    escaped: Counter[str] = Counter()
    first: dict[str, bytes] = {}
    cpu = 0.0
    done = 0
    batch = _CHILD_BATCH if target.leaks_descriptors else _PROGRESS_EVERY
    while done < count:
        inputs = [_next_input(rng, target, i) for i in range(done, min(count, done + batch))]
        seconds, kinds, firsts = (_in_child if target.leaks_descriptors else _run_inputs)(name, inputs)
        cpu += seconds
        escaped += kinds
        for kind, data in firsts.items():
            first.setdefault(kind, data)
        before, done = done, done + len(inputs)
        if done // _PROGRESS_EVERY > before // _PROGRESS_EVERY:  # so a run cut short says how far it got
            print(
                f"  {name}[{part}]: {done:,} inputs, {done / max(cpu, 1e-9):,.0f}/s, {sum(escaped.values())} escaped",
                file=sys.stderr,
                flush=True,
            )
    return name, count, cpu, escaped, first


def _next_input(rng: random.Random, target: Target, i: int) -> bytes:
    if i % 10 == 9:
        return rng.randbytes(rng.randint(0, 256))
    return mutate(rng, rng.choice(target.seeds), corpus=target.seeds)


def _run_inputs(name: str, inputs: list[bytes]) -> tuple[float, Counter[str], dict[str, bytes]]:
    """CPU seconds, escaped exceptions by type, and the first input of each type."""
    target = _target(name)
    escaped: Counter[str] = Counter()
    first: dict[str, bytes] = {}
    t0 = time.process_time()
    for data in inputs:
        exc = check(target, data)
        if exc is not None:
            kind = type(exc).__name__
            if kind not in first:
                first[kind] = data
                print(f"  {name}: {kind}: {str(exc)[:120]}", file=sys.stderr, flush=True)
            escaped[kind] += 1
    return time.process_time() - t0, escaped, first


def _in_child(name: str, inputs: list[bytes]) -> tuple[float, Counter[str], dict[str, bytes]]:
    """:func:`_run_inputs` in a forked child (``os.fork``: a pool's workers may not start
    processes), so what the parser leaks ends with it; a child that dies is reported as such."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child
        try:
            os.close(read)
            with os.fdopen(write, "wb") as out:
                pickle.dump(_run_inputs(name, inputs), out)
        finally:
            os._exit(0)
    os.close(write)
    with os.fdopen(read, "rb") as pipe:
        data = pipe.read()
    _, status = os.waitpid(pid, 0)
    if not data:
        print(f"  {name}: the child process died (wait status {status})", file=sys.stderr, flush=True)
        return 0.0, Counter({"ChildDied": len(inputs)}), {"ChildDied": inputs[0]}
    result: tuple[float, Counter[str], dict[str, bytes]] = pickle.loads(data)
    return result


def replay(paths: list[Path]) -> int:
    """Run saved inputs again; 1 when any still escapes."""
    names = {t.name for t in targets()}
    failed = 0
    for path in paths:
        name = next((n for n in sorted(names, key=len, reverse=True) if path.name.startswith(n + "-")), None)
        if name is None:
            print(f"{path}: the file name does not start with a parser name ({', '.join(sorted(names))})")
            failed = 1
            continue
        exc = check(_target(name), path.read_bytes())
        if exc is None:
            print(f"{path}: {name}: passes")
        else:
            failed = 1
            print(f"{path}: {name}: {type(exc).__name__}: {exc}")
            traceback.print_exception(exc)
    return failed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--inputs", type=int, default=1_000_000)
    parser.add_argument("--only", nargs="*", default=None, help="parser names (default: all)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--jobs", type=int, default=1, help="processes (default 1: in this one)")
    parser.add_argument("--out", type=Path, default=Path("fuzz-failures"))
    parser.add_argument("--replay", nargs="+", type=Path, default=None)
    args = parser.parse_args()
    if args.replay:
        return replay(args.replay)
    known = [t.name for t in targets()]
    unknown = set(args.only or ()) - set(known)
    if unknown:
        parser.error(f"unknown parser(s): {', '.join(sorted(unknown))}")
    names = list(dict.fromkeys(args.only)) if args.only else known  # in the order asked
    jobs = max(1, args.jobs)
    work = [
        (name, args.seed, part, args.inputs // jobs + (part < args.inputs % jobs))
        for name in names
        for part in range(jobs)
    ]
    failed = False
    print("| parser | inputs | inputs/s (CPU) | escaped exceptions |\n|---|---:|---:|---:|", flush=True)
    totals: dict[str, tuple[int, float, Counter[str]]] = {}
    with multiprocessing.Pool(jobs) if jobs > 1 else _InProcess() as pool:
        for name, count, seconds, escaped, first in pool.imap(fuzz, work):
            for kind, data in first.items():
                args.out.mkdir(parents=True, exist_ok=True)
                n = len(list(args.out.glob(f"{name}-{kind}-*.bin")))
                (args.out / f"{name}-{kind}-{n}.bin").write_bytes(data)
            done, cpu, kinds = totals.get(name, (0, 0.0, Counter()))
            totals[name] = (done + count, cpu + seconds, kinds + escaped)
            done, cpu, kinds = totals[name]
            if done == args.inputs:
                failed |= bool(kinds)
                detail = ", ".join(f"{k} {v:,}" for k, v in kinds.items())
                print(
                    f"| {name} | {done:,} | {done / max(cpu, 1e-9):,.0f} | {sum(kinds.values()):,}{' (' + detail + ')' if detail else ''} |",
                    flush=True,
                )
    return 1 if failed else 0


class _InProcess:
    """``Pool``'s ``imap`` in this process (``--jobs 1``)."""

    def __enter__(self) -> _InProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def imap(self, fn, work):  # type: ignore[no-untyped-def]
        return map(fn, work)


if __name__ == "__main__":
    sys.exit(main())
