"""Build the one C extension (sgd._astar); everything else is configured in pyproject.toml."""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension("sgd._astar", ["sgd/_astar.c"], extra_compile_args=["-O2"]),
    ]
)
