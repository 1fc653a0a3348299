"""Chunks: the pymunk spaces that hold the batched worlds of :mod:`.world`, a few hundred worlds each.

Pymunk's broad phase (Chipmunk's bounding-box trees) never rebalances, so one space holding thousands of worlds
along a line costs O(B) per query; a chunk holds :data:`~.world.CHUNK_WORLDS` worlds, added in bit-reversed
order (:func:`bit_reversed`) so its trees stay balanced, built with Python's cyclic GC paused (:func:`gc_paused`).
The collision types and ``pymunk.batch`` field sets here are shared with :mod:`.world_state` (pickling).
"""

from __future__ import annotations

import contextlib
import gc

import pymunk
import pymunk.batch as pmbatch

_AGENT_TYPE, _SENSOR_TYPE = 1, 2
_STATE_FIELDS = pmbatch.BodyFields.ANGLE | pmbatch.BodyFields.POSITION | pmbatch.BodyFields.VELOCITY
_CONTROL_FIELDS = pmbatch.BodyFields.ANGULAR_VELOCITY | pmbatch.BodyFields.FORCE
_SAVED_FIELDS = (
    pmbatch.BodyFields.ANGLE | pmbatch.BodyFields.POSITION | pmbatch.BodyFields.VELOCITY
    | pmbatch.BodyFields.ANGULAR_VELOCITY | pmbatch.BodyFields.FORCE | pmbatch.BodyFields.TORQUE
)  # records of 9 floats: angle, x, y, vx, vy, w, fx, fy, torque
_STATE_VERSION = 1


def bit_reversed(n: int) -> list[int]:
    """0..n-1 in bit-reversed order (0, n/2, n/4, 3n/4, ...): inserting worlds spread along a line this way
    keeps Chipmunk's (never rebalanced) bounding-box trees balanced instead of a chain."""
    bits = max(1, (n - 1).bit_length())
    order = (int(format(i, f"0{bits}b")[::-1], 2) for i in range(1 << bits))
    return [i for i in order if i < n]


@contextlib.contextmanager
def gc_paused():
    """Python's cyclic GC off while building tens of thousands of pymunk objects (each collection would scan them
    all: building 4,096 worlds took twice as long with it on)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


class Chunk:
    """One pymunk space holding worlds ``start .. stop - 1``, with the world's ``damping``.

    ``shapes`` lists its shapes in creation order (saved contacts name their shapes by position there);
    ``agent_rows`` are the ``pymunk.batch`` records that are agents and ``agent_flat`` the flat agent index
    ``b * N + n`` (over the whole world) of each.
    """

    def __init__(self, start: int, stop: int, damping: float):
        self.start, self.stop = start, stop
        self.space = pymunk.Space()
        self.space.damping = damping
        self.shapes: list[pymunk.Shape] = []
        self.agent_rows = self.agent_flat = self.control = None
        self.control_buf, self.state_buf = pmbatch.Buffer(), pmbatch.Buffer()
