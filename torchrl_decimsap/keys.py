"""TensorDict keys used on the wire.

Every module imports its keys from here; no key string is spelled twice.
"""

AGENTS = "agents"

# root, [B, 1]
DONE = "done"
TERMINATED = "terminated"
TRUNCATED = "truncated"
RESET = "_reset"
STEP_COUNT = "step_count"

# group "agents", [B, N, ...]
OBSERVATION = (AGENTS, "observation")
ACTION = (AGENTS, "action")
REWARD = (AGENTS, "reward")
TOUCHES = (AGENTS, "touches")
POSITION = (AGENTS, "position")
HEADING = (AGENTS, "heading")
AGENT_DONE = (AGENTS, "done")  # these three are done entries (full_done_spec), [B, N, 1]
AGENT_TERMINATED = (AGENTS, "terminated")
AGENT_TRUNCATED = (AGENTS, "truncated")
AGENT_MASK = (AGENTS, "mask")  # [B, N] bool observation: the agent's own episode runs (PettingZoo's "mask")
EPISODE_REWARD = (AGENTS, "episode_reward")
GOAL = (AGENTS, "goal")
GOAL_INDEX = (AGENTS, "goal_index")
MESSAGE = (AGENTS, "message")
IS_LEADER = (AGENTS, "is_leader")
MEMBER = (AGENTS, "member")  # [B, N] long: the population member playing each slot (populations only)

# optional inputs of reset: place agents at given poses (tests, figures)
SPAWN_POSITION = (AGENTS, "spawn_position")
SPAWN_HEADING = (AGENTS, "spawn_heading")


def reset_env_ids(tensordict, num_envs: int, device=None):
    """Indices of the worlds a reset applies to (flattened over any batch shape): those marked in
    ``tensordict["_reset"]``, or all of them; on ``device`` (default: the mask's, or the CPU). A reset
    synchronises here once (``nonzero``)."""
    import torch

    mask = None if tensordict is None else tensordict.get(RESET, None)
    if mask is None:
        return torch.arange(num_envs, device=device)
    return mask.reshape(-1).to(device).nonzero().squeeze(-1)
