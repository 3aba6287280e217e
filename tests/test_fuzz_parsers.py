"""Fuzzing every parser with hypothesis (seeded, a few seconds each; issue 20).

Each parser gets mutated seeds and arbitrary bytes; it must succeed or raise a one-line
SgdError (a device codec must not raise at all). A million inputs per parser:
``python tests/benchmarks/fuzz_parsers.py``.
"""

from __future__ import annotations

import random

import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from tests.helpers.fuzz import Target, check, mutate, targets

TARGETS = {t.name: t for t in targets()}
# file parsers through a temporary file (PBF, users XML, profiles) are slower per input
EXAMPLES = {"osm-pbf": 60, "osm-pbf-clip": 60, "users-xml": 100, "yaml-profile": 100}


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_no_parser_lets_an_exception_escape(name: str) -> None:
    target: Target = TARGETS[name]

    @seed(20261216)
    @settings(
        max_examples=EXAMPLES.get(name, 300),
        deadline=None,
        database=None,
        derandomize=True,
        suppress_health_check=list(HealthCheck),
    )
    @given(
        st.one_of(
            st.binary(max_size=512),
            st.tuples(st.integers(0, 2**32 - 1), st.sampled_from(target.seeds)).map(
                lambda pair: mutate(random.Random(pair[0]), pair[1])
            ),
        )
    )
    def run(data: bytes) -> None:
        escaped = check(target, data)
        assert escaped is None, f"{name}: {type(escaped).__name__}: {escaped} on {data[:200]!r}"

    run()


def test_the_seeds_themselves_parse() -> None:
    """The harness attacks real inputs: every seed is accepted as it is."""
    for target in TARGETS.values():
        for data in target.seeds:
            if target.name in ("nav", "adr", "osm-xml", "users-xml"):
                continue  # cut excerpts of real files (their end is missing on purpose); a partial users file
            target.parse(data)
