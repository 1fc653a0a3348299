"""Factories a user might name as ``env._target_`` (tests/test_app_factory.py): one that works (VMAS with fixed
targets, recording every call) and ones that break the contract in one way each."""

import json
import os

from torchrl_decimsap.envs.vmas_targets import vmas_targets

CALLS = "DECIMSAP_TEST_FACTORY_CALLS"
"""When set, a file to which :func:`recorded` appends one JSON line per call (from any process)."""


def recorded(num_envs, device, seed, max_steps, **kwargs):
    """The VMAS example, noting (num_envs, seed, max_steps, pid) of each call."""
    path = os.environ.get(CALLS)
    if path:
        with open(path, "a") as f:
            f.write(json.dumps({"num_envs": num_envs, "seed": seed, "max_steps": max_steps, "pid": os.getpid()}) + "\n")
    return vmas_targets(num_envs, device, seed, max_steps, **kwargs)


def not_an_env(num_envs, device, seed, max_steps, **kwargs):
    return {"num_envs": num_envs}


def twice_the_worlds(num_envs, device, seed, max_steps, **kwargs):
    """Not the batch the app asked for."""
    return vmas_targets(2 * num_envs, device, seed, max_steps, **kwargs)


NOT_CALLABLE = 3
