"""Generators of the package's own randomness (spawns, goals, leaders, messages) and the run's random streams.

A run's root ``seed`` is turned into one independent seed per stream with :func:`stream_seed` (numpy's
``SeedSequence``, keyed by the stream's name), so that, e.g., the evaluation's draws never shift the training's:
``STREAMS`` lists them.
"""

from __future__ import annotations

import zlib

import numpy as np
import torch

STREAMS = ("init", "spawn", "goals", "coordinator", "ppo", "evaluation", "authors_evaluation")
"""init: torch's global generator (network initialisation, the policy's action draws in collection); spawn: the
training env's start positions; goals: GoalConditioning's own draws; coordinator: goals, leaders, messages;
ppo: the minibatch order; evaluation: the evaluation env's start positions and its action draws; authors_evaluation:
the same for the authors' fixed-budget evaluation (:mod:`torchrl_decimsap.training.authors_evaluation`)."""


def stream_seed(seed: int, stream: str, worker: int | None = None) -> int:
    """The seed of ``stream`` (one of :data:`STREAMS`) derived from the root ``seed`` (a 63-bit integer).

    ``worker`` (0, 1, ...): the same stream of one collection worker process
    (:mod:`torchrl_decimsap.training.collection`), independent of every other worker's and of the in-process one.
    """
    if stream not in STREAMS:
        raise ValueError(f"unknown random stream {stream!r}; allowed: {list(STREAMS)}")
    key = zlib.crc32(stream.encode())
    spawn_key = (key,) if worker is None else (key, int(worker) + 1)
    state = np.random.SeedSequence(int(seed), spawn_key=spawn_key).generate_state(2, np.uint32)
    return int((int(state[0]) << 32 | int(state[1])) & (2**63 - 1))


def make_generator(seed: int | None = None, device=None) -> torch.Generator:
    """A generator on ``device`` (default the CPU) seeded with ``seed``, or, when ``None``, from torch's global
    generator. The goal layer's generators live on the device of the data they draw for: a CUDA generator draws
    CUDA tensors without a host round trip.

    Drawing the default from the global generator (rather than calling ``torch.seed()``, which re-seeds it)
    keeps a program that calls ``torch.manual_seed`` reproducible end to end.
    """
    gen = torch.Generator() if device is None else torch.Generator(device=device)
    gen.manual_seed(int(torch.randint(0, 2**62, ())) if seed is None else int(seed))
    return gen
