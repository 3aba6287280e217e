"""The documentation: the site builds with ``mkdocs build --strict``, and its examples run.

Every fenced ``python`` and ``sh`` (``bash``, ``shell``) block of README.md and docs/ is executed,
page by page in the order it appears, in a temporary directory that holds a copy of ``examples/``
and ``tests/data/`` (read-only, as a link), so that a later example of a page may use the files an
earlier one wrote. Shell blocks run the installed ``sgd`` under ``bash -eo pipefail``; Python blocks
run in this process, each in a fresh namespace. A leading ``pip install … &&`` is dropped: the
package under test is installed already.

A block is not run when the line before its fence is

- ``<!-- not-run: REASON -->`` — REASON says why (the robot's serial ports, the network, a server
  that runs until it is stopped, minutes of CPU); the page says so in words too;
- ``<!-- test-command: … -->`` — the README's test command, which is what runs this test.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
README = ROOT / "README.md"

_FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,}|~{3,})(?P<lang>[\w+-]*)[^\n]*$")
_NOT_RUN = re.compile(r"^<!--\s*not-run:\s*(?P<reason>.*?)\s*-->$")
_TEST_COMMAND = re.compile(r"^<!--\s*test-command\b.*-->$")
_PIP_PREFIX = re.compile(r"^pip install [^&|;]*&&\s*")
_RUN_LANGS = {"python": "python", "py": "python", "sh": "sh", "bash": "sh", "shell": "sh"}


@dataclass(frozen=True)
class Example:
    """One fenced block of a page: where it is, its language, its code, why it is not run."""

    page: Path
    line: int
    lang: str
    code: str
    skip_reason: str | None

    @property
    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def collect_examples(page: Path) -> list[Example]:
    """The fenced python and shell blocks of a markdown page, in order."""
    lines = page.read_text(encoding="utf-8").split("\n")
    examples: list[Example] = []
    i = 0
    while i < len(lines):
        match = _FENCE.match(lines[i])
        if match is None:
            i += 1
            continue
        fence, lang, start = match["fence"], match["lang"].lower(), i
        i += 1
        body: list[str] = []
        while i < len(lines) and not lines[i].strip().startswith(fence):
            body.append(lines[i])
            i += 1
        i += 1  # the closing fence
        if lang not in _RUN_LANGS:
            continue
        before = next((lines[j].strip() for j in range(start - 1, -1, -1) if lines[j].strip()), "")
        skip: str | None = None
        not_run = _NOT_RUN.match(before)
        if not_run is not None:
            skip = not_run["reason"]
            assert skip, f"{page}:{start + 1}: a not-run marker must say why"
        elif _TEST_COMMAND.match(before):
            skip = "the test command itself (what CI runs)"
        indent = len(match["indent"])
        code = "\n".join(line[indent:] for line in body) + "\n"
        examples.append(Example(page, start + 1, _RUN_LANGS[lang], code, skip))
    return examples


def _pages() -> list[Path]:
    return [README, *sorted(DOCS.rglob("*.md"))]


def _workdir(tmp_path: Path) -> Path:
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "data").symlink_to(ROOT / "tests" / "data", target_is_directory=True)
    return tmp_path


def _run_shell(example: Example, cwd: Path) -> None:
    script = "\n".join(_PIP_PREFIX.sub("", line) for line in example.code.splitlines())
    bindir = str(Path(sys.executable).parent)
    env = {**os.environ, "PATH": bindir + os.pathsep + os.environ.get("PATH", ""), "MPLBACKEND": "Agg"}
    done = subprocess.run(
        ["bash", "-eo", "pipefail", "-c", script],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )
    assert done.returncode == 0, (
        f"{example.where}: the shell example failed (exit {done.returncode})\n{script}\n"
        f"--- stdout\n{done.stdout[-3000:]}\n--- stderr\n{done.stderr[-3000:]}"
    )


def _run_python(example: Example) -> None:
    # blank lines in front: a traceback names the page's own line numbers
    code = compile("\n" * example.line + example.code, str(example.page), "exec")
    namespace: dict[str, object] = {"__name__": "__docs_example__"}
    exec(code, namespace)


def _pages_with_examples() -> list[Path]:
    return [page for page in _pages() if any(e.skip_reason is None for e in collect_examples(page))]


@pytest.mark.slow
@pytest.mark.parametrize("page", _pages_with_examples(), ids=lambda p: str(p.relative_to(ROOT)))
def test_the_examples_of_a_page_run(page: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    runnable = [e for e in collect_examples(page) if e.skip_reason is None]
    cwd = _workdir(tmp_path)
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    for example in runnable:
        if example.lang == "sh":
            _run_shell(example, cwd)
        else:
            _run_python(example)


def test_every_page_marks_what_it_does_not_run() -> None:
    """Every block is runnable or says why not; and the docs hold examples at all."""
    examples = [e for page in _pages() for e in collect_examples(page)]
    assert sum(e.skip_reason is None for e in examples) >= 20
    for e in examples:
        assert e.skip_reason is None or len(e.skip_reason) >= 10, f"{e.where}: say why it is not run"


def test_the_readme_is_one_page_with_the_test_command() -> None:
    lines = README.read_text(encoding="utf-8").split("\n")
    assert len(lines) <= 250, f"README.md has {len(lines)} lines; the rest belongs in docs/"
    marker = next(i for i, line in enumerate(lines) if line.startswith("<!-- test-command"))
    assert lines[marker + 1] == "```sh"
    assert lines[marker + 2] == "pip install '.[test,docs]' && pytest -q -n 2 --dist loadfile"


def test_the_example_paths_of_the_docs_exist() -> None:
    """Every ``examples/…`` path the README and the docs mention is a file of the repository."""
    mentioned = re.compile(r"(?<![\w/.-])(examples/[\w./-]*[\w])")
    missing = []
    for page in _pages():
        for number, line in enumerate(page.read_text(encoding="utf-8").split("\n"), 1):
            for path in mentioned.findall(line):
                if not (ROOT / path).exists():
                    missing.append(f"{page.relative_to(ROOT)}:{number}: {path}")
    assert not missing, "\n".join(missing)


@pytest.mark.slow
def test_the_site_builds_strict(tmp_path: Path) -> None:
    """``mkdocs build --strict``: no broken link, no page outside the nav, no docstring griffe rejects."""
    try:
        import mkdocs  # noqa: F401
        import mkdocstrings  # noqa: F401
    except ImportError:
        pytest.skip("mkdocs is not installed: pip install '.[docs]'")
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "mkdocs",
            "build",
            "--strict",
            "-f",
            str(ROOT / "mkdocs.yml"),
            "-d",
            str(tmp_path / "site"),
        ],
        cwd=ROOT,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-5000:]
    assert (tmp_path / "site" / "api" / "routing" / "index.html").exists()
