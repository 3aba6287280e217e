"""A scan's distance channel converted once: the same read-only array for the same channel."""

from __future__ import annotations

import numpy as np
import pytest

from sgd.devices.messages import LidarChannel
from sgd.drive.lidarvalues import channel_values


def _channel(values: tuple[int, ...]) -> LidarChannel:
    return LidarChannel(name="DIST1", scale=1.0, offset=0.0, start_angle=-450000, step=3333, values=values)


def test_the_same_channel_gives_the_same_read_only_array() -> None:
    a = _channel((1000, 0, 2500))
    first = channel_values(a)
    assert first.dtype == np.float64 and first.tolist() == [1000.0, 0.0, 2500.0]
    assert channel_values(a) is first  # converted once
    with pytest.raises(ValueError, match="read-only"):
        first[0] = 5.0  # no reader changes what the next one gets
    # an equal but other channel (the next scan, the same ranges) is converted anew
    b = _channel((1000, 0, 2500))
    second = channel_values(b)
    assert second is not first and np.array_equal(second, first)
    assert channel_values(_channel((7,))).tolist() == [7.0]
    assert channel_values(b) is not second  # only the last channel is kept
