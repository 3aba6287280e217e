"""Start-up time of the ``sgd`` command: ``sgd --help`` and a route on the embedded park.

Runs the installed ``sgd`` (the one beside this Python, else on PATH) as a new process each
time, so every run pays the interpreter's start and every import — what a user waits for —
and prints the median (and the quartiles) of N runs of wall time and of CPU time (user + sys
of the child: what a loaded machine inflates least), beside a bare ``python -c pass`` as the
floor no Python command can go below, as a ratio to it, and the imports that are the floor of
each command whatever sgd does: typer for ``sgd --help``; numpy (with the one OpenBLAS thread
``sgd route`` asks for) and typer for a route. ``typer + pydantic`` is what typer's own option
conversion would add (sgd_cli.coercion skips it for plain values). The cases run round-robin,
one run of each per round, so a change of the machine's load hits all of them alike.

    python tests/benchmarks/bench_cli_startup.py            # 15 runs each
    python tests/benchmarks/bench_cli_startup.py --runs 31
    python tests/benchmarks/bench_cli_startup.py --compare main=/tmp/sgd-main   # another sgd beside

Targets (issues 14, 19): ``sgd --help`` ≤ 0.15 s, ``sgd route`` on the park ≤ 0.4 s. On a busy
machine the figures rise with the load; CPU time and the ratio to the floor say more then.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROUTE = ["route", "Berliner Tor 21", "--from", "53.5537574,10.0240248"]


def sgd_binary() -> str:
    """The ``sgd`` of this environment."""
    beside = Path(sys.executable).with_name("sgd")
    if beside.exists():
        return str(beside)
    found = shutil.which("sgd")
    if found is None:
        raise SystemExit("bench_cli_startup: no sgd command found (pip install -e . first)")
    return found


def time_runs(argv: list[str], runs: int) -> list[tuple[float, float]]:
    """(wall s, CPU s) of ``runs`` fresh processes of ``argv`` (each must exit 0)."""
    env = {**os.environ, "COLUMNS": "80"}
    times = []
    for _ in range(runs):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        done = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, check=False)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        times.append((wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime))
        if done.returncode != 0:
            raise SystemExit(f"bench_cli_startup: {' '.join(argv)} failed: {done.stderr.decode()[-500:]}")
    return times


def compile_bytecode(sgd: str) -> None:
    """One run that may write .pyc files (as ``pip install`` does), even under PYTHONDONTWRITEBYTECODE."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    subprocess.run([sgd, *ROUTE], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, check=False)


def _quartiles(values: list[float]) -> tuple[float, float, float]:
    if len(values) == 1:
        return values[0], values[0], values[0]
    q1, med, q3 = statistics.quantiles(values, n=4)
    return q1, med, q3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=15, help="runs of each command (median of them)")
    parser.add_argument(
        "--compare",
        action="append",
        default=[],
        metavar="LABEL=PATH",
        help="also time another sgd command (e.g. a checkout of main), in the same rounds",
    )
    args = parser.parse_args()
    sgd = sgd_binary()
    one_thread = "import os; os.environ['OPENBLAS_NUM_THREADS'] = '1'; import numpy"
    cases = {
        "python -c pass (floor)": [sys.executable, "-c", "pass"],
        "python: import typer": [sys.executable, "-c", "import typer"],
        "python: typer + pydantic": [sys.executable, "-c", "import typer, pydantic"],
        "python: import numpy": [sys.executable, "-c", "import numpy"],
        "python: numpy (1 BLAS thr.)": [sys.executable, "-c", one_thread],
        "python: numpy 1 thr. + typer": [sys.executable, "-c", f"{one_thread}, typer"],
        "sgd --help": [sgd, "--help"],
        "sgd route --help": [sgd, "route", "--help"],
        "sgd route (embedded park)": [sgd, *ROUTE],
    }
    for spec in args.compare:
        label, _, other = spec.partition("=")
        cases[f"sgd --help ({label})"] = [other, "--help"]
        cases[f"sgd route ({label})"] = [other, *ROUTE]
        compile_bytecode(other)
    compile_bytecode(sgd)
    # round-robin: each round runs every case once, so a change of the machine's load hits all alike
    results: dict[str, list[tuple[float, float]]] = {name: [] for name in cases}
    for _ in range(args.runs):
        for name, argv in cases.items():
            results[name].extend(time_runs(argv, 1))
    floor = statistics.median(w for w, _ in results["python -c pass (floor)"])
    print(
        f"{'command':<30}{'wall s':>8}{'q1':>7}{'q3':>7}{'CPU s':>8}{'q1':>7}{'q3':>7}{'× floor':>9}  ({args.runs} runs)"
    )
    for name, times in results.items():
        wq1, wmed, wq3 = _quartiles([w for w, _ in times])
        cq1, cmed, cq3 = _quartiles([c for _, c in times])
        print(f"{name:<30}{wmed:>8.3f}{wq1:>7.3f}{wq3:>7.3f}{cmed:>8.3f}{cq1:>7.3f}{cq3:>7.3f}{wmed / floor:>9.1f}")
    load = os.getloadavg()[0]
    print(f"load average (1 min): {load:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
