"""Generators of the package's own randomness (spawns, goals, leaders, messages)."""

from __future__ import annotations

import torch


def make_generator(seed: int | None = None) -> torch.Generator:
    """A CPU generator seeded with ``seed``, or, when ``None``, from torch's global generator.

    Drawing the default from the global generator (rather than calling ``torch.seed()``, which re-seeds it)
    keeps a program that calls ``torch.manual_seed`` reproducible end to end.
    """
    gen = torch.Generator()
    gen.manual_seed(int(torch.randint(0, 2**62, ())) if seed is None else int(seed))
    return gen
