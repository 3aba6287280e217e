"""Robot logs (``sgd log``): recording the devices to MCAP, and reading, summarising,
exporting, plotting, importing and replaying such logs.

- :mod:`sgd.robotlog.schemas` — the channels' JSON schemas (Foxglove well-known ones where they exist).
- :mod:`sgd.robotlog.convert` — device messages → log records (topics, sample times).
- :mod:`sgd.robotlog.mcapio` — :class:`LogWriter` and the truncation-tolerant :func:`read_log`.
- :mod:`sgd.robotlog.record` — recording from real ports or from the simulator.
- :mod:`sgd.robotlog.info`, :mod:`~sgd.robotlog.export`, :mod:`~sgd.robotlog.plot`,
  :mod:`~sgd.robotlog.rosimport`, :mod:`~sgd.robotlog.replay` — the other subcommands.

(Named ``robotlog`` so that nothing shadows the standard library's ``logging``.)
"""

from __future__ import annotations
