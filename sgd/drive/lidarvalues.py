"""A scan's channel as a NumPy array, converted once per scan.

In one control cycle several parts of the drive read the same telegram's distance channel —
the plausibility check, the cross-check of the sensors, the lidar layer and the scan matcher —
and the conversion of its 811 integers to an array costs 50–70 µs each time. The last channel
converted is kept (a reference to it, so that ``is`` identifies it) with its array, read-only:
no reader can change what the next one gets.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sgd.devices.messages import LidarChannel

__all__ = ["channel_values"]

# (channel, its values): replaced as a whole, so a reader in another thread sees one pair or
# the other, never a mixture (at worst it converts the channel once more)
_last: tuple[LidarChannel, NDArray[np.float64]] | None = None


def channel_values(channel: LidarChannel) -> NDArray[np.float64]:
    """``channel.values`` as a read-only float array (the same array for the same channel)."""
    global _last
    last = _last
    if last is not None and last[0] is channel:
        return last[1]
    values = np.asarray(channel.values, dtype=float)
    values.flags.writeable = False
    _last = (channel, values)
    return values
