"""The Cooperative Landmarks world: layouts, the batched pymunk world, the TorchRL and PettingZoo envs.

Imported lazily: the layouts (:mod:`.layouts`) and actions (:mod:`.actions`) need no physics, so configs and the
goal layer read them without importing pymunk; the world and the envs import it on first use.
"""

from __future__ import annotations

from ..lazy import lazy_exports

_EXPORTS = {
    "LandmarksEnv": "landmarks", "LAYOUTS": "layouts", "Landmark": "layouts", "Layout": "layouts",
    "get_layout": "layouts", "register_layout": "layouts", "LandmarksParallelEnv": "pettingzoo",
    "parallel_env": "pettingzoo", "NULL_ACTION": "actions", "LandmarksWorld": "world", "decode_action": "actions",
    "encode_action": "actions",
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
