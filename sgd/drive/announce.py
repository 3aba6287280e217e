"""Telling the user what comes: the route's instructions, announced ahead, as text and speech.

:class:`Announcer` holds the route's instructions (``instructions`` of the route document:
``at_m`` metres from the start, ``text``) and, as the robot's progress along the path grows,
announces each one ``lead_m`` metres or ``lead_s`` seconds ahead (whichever is farther); the
departure at once, the arrival when the follower has arrived. Messages of the drive itself
(a stop for an obstacle, the battery) go through :meth:`Announcer.say` too.

Every announcement goes to ``sink(text)`` (the CLI writes it to stderr; the log records it)
and, with ``speak=True``, to espeak-ng when it is installed (``espeak-ng`` on the PATH): the
speech runs in its own process and a missing or failing espeak-ng is never an error.
"""

from __future__ import annotations

import logging
import shutil
import subprocess
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["Announcement", "Announcer", "Speech"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class Announcement:
    """Something said: when (host seconds), what kind (``instruction``, ``arrive``, ``drive``), the text."""

    t: float
    kind: str
    text: str


class Speech:
    """espeak-ng, when present; otherwise silence (see the module docstring)."""

    def __init__(self, *, enabled: bool, voice: str = "en", rate_wpm: int = 160) -> None:
        self.program = shutil.which("espeak-ng") if enabled else None
        if enabled and self.program is None:
            log.warning("--speak: espeak-ng is not installed; announcements are text only")
        self.voice = voice
        self.rate = rate_wpm
        self._current: subprocess.Popen[bytes] | None = None

    @property
    def available(self) -> bool:
        return self.program is not None

    def say(self, text: str) -> None:
        if self.program is None:
            return
        try:
            # A new announcement replaces one still being spoken: the newest is the one that matters.
            if self._current is not None and self._current.poll() is None:
                self._current.terminate()
            self._current = subprocess.Popen(
                [self.program, "-v", self.voice, "-s", str(self.rate), "--", text],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        except OSError as exc:
            log.warning("espeak-ng failed (%s); announcements are text only from now on", exc)
            self.program = None

    def close(self) -> None:
        if self._current is not None and self._current.poll() is None:
            try:
                self._current.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self._current.terminate()


class Announcer:
    """Announces the route's instructions ahead of the robot (see the module docstring).

    Parameters
    ----------
    sink
        Called with each :class:`Announcement`.
    speech
        Where the text is spoken (or ``None``).
    lead_m, lead_s
        How far ahead an instruction is announced: the farther of ``lead_m`` metres and
        ``lead_s`` seconds at the current speed.
    """

    def __init__(
        self,
        sink: Callable[[Announcement], None] | None = None,
        *,
        speech: Speech | None = None,
        lead_m: float = 8.0,
        lead_s: float = 6.0,
    ) -> None:
        self.sink = sink
        self.speech = speech
        self.lead_m = lead_m
        self.lead_s = lead_s
        self._pending: list[tuple[float, str, str]] = []  # (at_m, type, text)
        self.said: list[Announcement] = []
        self._last_text: str | None = None

    def set_route(self, instructions: Sequence[Mapping[str, Any]], *, offset_m: float = 0.0) -> None:
        """Take a (new) route's instructions; ``offset_m`` is the path length already behind."""
        self._pending = []
        for ins in instructions:
            at = ins.get("at_m")
            text = ins.get("text")
            if not isinstance(at, (int, float)) or not isinstance(text, str) or not text:
                continue
            self._pending.append((float(at) + offset_m, str(ins.get("type") or ""), text))
        self._pending.sort(key=lambda p: p[0])

    def say(self, t: float, text: str, *, kind: str = "drive", repeat: bool = False) -> None:
        """Announce ``text`` now (not again when it was the last thing said, unless ``repeat``)."""
        if text == self._last_text and not repeat:
            return
        self._last_text = text
        item = Announcement(t, kind, text)
        self.said.append(item)
        if self.sink is not None:
            self.sink(item)
        if self.speech is not None:
            self.speech.say(text)

    def update(self, t: float, progress_m: float, speed: float, *, arrived: bool = False) -> None:
        """Announce what is due at ``progress_m`` metres along the path."""
        ahead = max(self.lead_m, self.lead_s * max(speed, 0.0))
        while self._pending:
            at, kind, text = self._pending[0]
            if kind == "arrive" and not arrived:
                break
            if kind != "arrive" and at > progress_m + ahead:
                break
            self._pending.pop(0)
            self.say(t, text, kind="arrive" if kind == "arrive" else "instruction", repeat=True)
