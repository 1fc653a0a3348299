"""The agents' action space (SPEC.md section 2, "Actions and physics").

One categorical of 9 per agent: ``action = 3 * force_index + turn_index`` with indices 0, 1, 2 meaning -1, 0, +1
(:func:`encode_action`); :data:`NULL_ACTION` (4: no force, no turn) does nothing, and is what a finished agent
plays.
"""

from __future__ import annotations

import torch

N_ACTIONS = 9
NULL_ACTION = 4


def encode_action(force: int | torch.Tensor, turn: int | torch.Tensor):
    """Categorical action from the two actuator values, each in {-1, 0, +1}."""
    return 3 * (force + 1) + (turn + 1)


def decode_action(action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(force, turn) values in {-1, 0, +1} from categorical actions."""
    return action // 3 - 1, action % 3 - 1
