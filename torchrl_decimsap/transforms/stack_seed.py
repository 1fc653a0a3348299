"""``env.set_seed`` of a goal stack: one root seed for every random stream of the stack (docs/TRAINING.md "Random
streams"). :class:`~.goal_conditioning.GoalConditioning` installs it when it joins a ``TransformedEnv``."""

from __future__ import annotations

import torch
from torchrl._utils import seed_generator
from torchrl.envs import Compose, TransformedEnv

from ..seeding import stream_seed
from .null_action import env_attribute


def seed_stack(env: TransformedEnv, seed: int | None = None, static_seed: bool = False) -> int | None:
    """Seed every random stream of a goal stack from ``seed`` (module docstring "Seeding"; docs/TRAINING.md "Random streams").

    The base env's spawn generator gets ``stream_seed(seed, "spawn")`` and every transform with a ``seed_stream``
    (GoalConditioning: ``"goals"``, GoalCoordinator: ``"coordinator"``) gets ``stream_seed(seed, seed_stream)``
    through its ``set_seed``: the streams a training run derives from its root seed. ``seed=None`` draws the root
    from torch's global generator. Returns what ``EnvBase.set_seed`` returns: the next seed in TorchRL's chain
    (``seed`` itself with ``static_seed``).
    """
    root = int(torch.randint(0, 2**62, ())) if seed is None else int(seed)
    bits = env_attribute(env, "seed_bits", 32)  # VMAS, PettingZoo and gymnasium take 32-bit seeds
    env.base_env.set_seed(stream_seed(root, "spawn") % 2**bits)
    pending = [env.transform]
    while pending:  # the transforms of the stack, nested Composes included
        t = pending.pop()
        if isinstance(t, Compose):
            pending.extend(t.transforms)
        elif isinstance(getattr(t, "seed_stream", None), str):
            t.set_seed(stream_seed(root, t.seed_stream))
    return seed if seed is None or static_seed else seed_generator(seed)


class _StackSeed:
    """``env.set_seed`` of a goal stack: TorchRL's ``TransformedEnv.set_seed`` seeds its base env only."""

    def __init__(self, env: TransformedEnv):
        self.env = env

    def __call__(self, seed: int | None = None, static_seed: bool = False) -> int | None:
        return seed_stack(self.env, seed, static_seed)
