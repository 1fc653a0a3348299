"""Saving and restoring a :class:`~.world.LandmarksWorld` (pickling, ``copy.deepcopy``; SPEC.md section 2).

The state is every body's pose, velocities and forces, each space's cached contacts with their accumulated
impulses, its time stamp and last time step (which decide the next step's warm start), and the last touches; the
spaces are rebuilt from it. The touch counters of the sensor callbacks restart from "no contact", which gives the
same touches (see :func:`space_state`). This reads and writes Chipmunk's contact cache through pymunk's
low-level ``ffi``/``lib``, tested against every step of a copied world (``tests/test_world_scaling.py``).
"""

from __future__ import annotations

import numpy as np
import pymunk
import pymunk.batch as pmbatch
from pymunk._chipmunk_cffi import ffi, lib

from .chunks import _AGENT_TYPE, _SAVED_FIELDS, _SENSOR_TYPE, _STATE_VERSION


def save_state(world) -> dict:
    """The state of ``world`` (a :class:`~.world.LandmarksWorld`) as plain data."""
    bodies = np.empty((world.num_worlds * world.n_agents, 9), dtype=np.float64)
    spaces = []
    buf = pmbatch.Buffer()
    for chunk in world._chunks:
        buf.clear()
        pmbatch.get_space_bodies(chunk.space, _SAVED_FIELDS, buf)
        rec = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, 9)
        bodies[chunk.agent_flat] = rec[chunk.agent_rows]
        spaces.append(space_state(chunk))
    return {
        "version": _STATE_VERSION,
        "layout": world.layout, "num_worlds": world.num_worlds, "n_agents": world.n_agents,
        "chunk_size": world.chunk_size,
        "bodies": bodies, "spaces": spaces,
        "touched": world._touched.copy(), "substep": world._substep,  # _in_contact restarts at 0: space_state
        "positions": world.positions.clone(), "headings": world.headings.clone(),
        "velocities": world.velocities.clone(),
    }


def load_state(world, state: dict) -> None:
    """(Re)build ``world``'s spaces and bodies from :func:`save_state`'s data."""
    if state.get("version") != _STATE_VERSION:
        raise ValueError(f"cannot restore a LandmarksWorld saved with state version {state.get('version')!r}; "
                         f"this version reads {_STATE_VERSION}")
    for chunk in getattr(world, "_chunks", ()):  # re-seating: the old spaces must not call back when freed
        chunk.space.on_collision(_AGENT_TYPE, _SENSOR_TYPE, begin=pymunk.empty_callback,
                                 separate=pymunk.empty_callback)
    world._build(state["layout"], state["num_worlds"], state["n_agents"], state["chunk_size"])
    bodies = state["bodies"].tolist()
    for body, (angle, x, y, vx, vy, w, fx, fy, torque) in zip(world._bodies, bodies):
        body.position = (x, y)  # in the space's coordinates, as saved: no offset arithmetic
        body.angle = angle
        body.velocity = (vx, vy)
        body.angular_velocity = w
        body.force = (fx, fy)
        body.torque = torque
    for chunk, saved in zip(world._chunks, state["spaces"]):
        restore_space(chunk, saved)
    world._touched[:] = state["touched"]
    world._substep = state["substep"]
    world.positions = state["positions"].clone()
    world.headings = state["headings"].clone()
    world.velocities = state["velocities"].clone()


def space_state(chunk) -> dict:
    """A space's clock, last time step and cached solid contacts (shapes named by their index in
    ``chunk.shapes``).

    The cached contacts carry the accumulated impulses that warm-start the solver at the next step (and whether
    a contact is new), so they are part of the state. Sensor contacts are left out: a rebuilt space starts with
    none and with ``_in_contact`` at zero, so a touch that lasts across the copy fires ``begin`` at the first
    collision check, which counts it as the original's lasting contact counts, and one that ended fires
    nothing, as the original's ``separate`` at check 0 counts nothing (see ``LandmarksWorld._on_separate``).
    """
    space = chunk.space
    index = {int(ffi.cast("uintptr_t", shape._shape)): i for i, shape in enumerate(chunk.shapes)}
    arbiters = []
    handle_list: list = []
    handle = ffi.new_handle(handle_list)
    lib.cpSpaceEachCachedArbiter(space._space, lib.ext_cpArbiterIteratorFunc, handle)
    contact_size = ffi.sizeof("cpContact")
    for arb in handle_list:
        ia, ib = index[int(ffi.cast("uintptr_t", arb.a))], index[int(ffi.cast("uintptr_t", arb.b))]
        if chunk.shapes[ia].sensor or chunk.shapes[ib].sensor:
            continue
        arbiters.append((
            ia, ib, arb.e, arb.u, (arb.surface_vr.x, arb.surface_vr.y), (arb.n.x, arb.n.y),
            int(arb.swapped), int(arb.stamp), int(arb.state),
            bytes(ffi.buffer(arb.contacts, arb.count * contact_size)) if arb.count else b"",
        ))
    return {
        "stamp": int(lib.cpSpaceGetTimestamp(space._space)),
        "dt": float(lib.cpSpaceGetCurrentTimeStep(space._space)),
        "shape_ids": int(lib.cpSpaceGetShapeIDCounter(space._space)),
        "arbiters": arbiters,
    }


def restore_space(chunk, saved: dict) -> None:
    """Put :func:`space_state`'s clock and cached contacts back into a rebuilt space."""
    space = chunk.space
    if int(lib.cpSpaceGetShapeIDCounter(space._space)) != saved["shape_ids"]:
        raise RuntimeError("the rebuilt space numbered its shapes differently from the saved one")
    lib.cpSpaceSetTimestamp(space._space, saved["stamp"])  # before the contacts: their buffers are stamped
    lib.cpSpaceSetCurrentTimeStep(space._space, saved["dt"])
    contact_size = ffi.sizeof("cpContact")
    for ia, ib, e, u, surface_vr, normal, swapped, stamp, arb_state, contacts in saved["arbiters"]:
        arb = lib.cpArbiterNew(chunk.shapes[ia]._shape, chunk.shapes[ib]._shape)
        arb.e, arb.u = e, u
        arb.surface_vr.x, arb.surface_vr.y = surface_vr
        arb.n.x, arb.n.y = normal
        arb.stamp, arb.state = stamp, arb_state
        count = len(contacts) // contact_size
        arb.count = count
        arb.contacts = lib.cpContactArrAlloc(count)  # copied into the space's buffers, then freed, by the call
        if count:
            ffi.memmove(arb.contacts, contacts, len(contacts))
        lib.cpSpaceAddCachedArbiter(space._space, arb)
        arb.swapped = swapped  # the call above re-derives it from the handlers; the next update does anyway
