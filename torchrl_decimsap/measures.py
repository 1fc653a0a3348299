"""Training-time measures computed from a collected batch (SPEC.md section 7).

A batch is what a TorchRL collector returns for the goal stack (any leading shape, e.g. ``[B, T]``); its
finished episodes are the transitions whose ``("next", "done")`` is set, where ``("next", "agents", ...)``
holds each agent's goal, message, role and ``episode_reward`` (accumulated across batch boundaries by
:class:`~torchrl_decimsap.transforms.GoalConditioning`, so an episode cut by a batch boundary counts when it
finishes).

- **alignment**: among finished episodes in which at least one agent holds a cooperative goal, the share in
  which all agents hold the same goal (independent uniform sampling: 1/9 with 3 landmarks, 1/27 with 6);
- **alignment per pair of members** (populations, ``train/pair/<a>-<b>/alignment``, a < b): among finished
  episodes in which members a and b both played and one of them held a cooperative goal, the share in which
  they held the same goal (with two agents: the alignment of the episodes that pair played);
- **per-goal alignment** (cooperative goal g): among finished episodes in which some agent holds g, the share
  in which every agent holds g;
- **per-goal reward**: the mean episode reward of the agents that held goal g;
- **message entropy**: entropy (nats) of the messages used in the finished episodes (gcg only);
- **normalised reward**: group reward over the best group reward the agents' goals allow (1 per agent on a
  cooperative goal, 1/beta on an individual one);
- **episode length**: steps of the finished episodes;
- **the authors' normalised reward** (``reward_normalized_authors``, SPEC 6 "The authors' measure"): the mean
  group reward of the finished episodes over the constant :func:`authors_constant` of the training goal set,
  the number the authors' training curves show (``docs/TRAINING.md`` "The two normalised rewards").

Every key is present on every call (NaN when no episode finished), so ``metrics.jsonl`` rows share one shape.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict, TensorDictBase

from . import keys
from .goals import GoalSpace

EPISODE_KEYS = ("goal_index", "message", "is_leader", "episode_reward", "member")


def finished_episodes(batch: TensorDictBase, group: str = keys.AGENTS) -> TensorDict:
    """``[E, N]``: goal_index, message, is_leader, episode_reward (and, with a population, member) of the episodes
    that finished in ``batch`` (any leading shape; ``group``: the env's agent group), on the batch's device."""
    done = batch.get(("next", keys.DONE)).reshape(-1)
    agents = batch.get(("next", group))
    n_agents = agents.batch_size[-1]
    flat = agents.reshape(-1, n_agents)
    present = [k for k in EPISODE_KEYS if k in flat.keys()]
    out = flat.select(*present)[done]
    if "episode_reward" in present:
        out.set("episode_reward", out.get("episode_reward").reshape(out.batch_size))
    steps = batch.get(("next", keys.STEP_COUNT), None)
    if steps is not None:
        out.set("length", steps.reshape(-1)[done].unsqueeze(-1).expand(out.batch_size).clone())
    return out


def alignment(goal_index: torch.Tensor, goal_space: GoalSpace) -> float:
    """Share of episodes ``[E, N]`` with all agents on the same goal, among those with a cooperative goal."""
    coop = goal_space.to(goal_index.device).is_cooperative[goal_index].any(-1)
    if not coop.any():
        return math.nan
    same = (goal_index == goal_index[:, :1]).all(-1)
    return float(same[coop].float().mean())


def pair_alignment(goal_index: torch.Tensor, members: torch.Tensor, goal_space: GoalSpace,
                   n_members: int) -> dict[str, float]:
    """Per unordered pair of members ``"a-b"`` (a < b; every pair, NaN when it has no such episode): among the
    episodes ``[E, N]`` in which both played and one held a cooperative goal, the share with the same goal."""
    goal_index, members = goal_index.cpu(), members.cpu()  # a handful of floats: computed on the host
    coop = goal_space.to('cpu').is_cooperative[goal_index]
    hits, counts = torch.zeros(n_members * n_members), torch.zeros(n_members * n_members)
    n = goal_index.shape[-1]
    for i in range(n):  # slot pairs (a handful), vectorised over the episodes
        for j in range(i + 1, n):
            a, b = members[:, i], members[:, j]
            cell = torch.minimum(a, b) * n_members + torch.maximum(a, b)
            counted = coop[:, i] | coop[:, j]
            same = (goal_index[:, i] == goal_index[:, j]) & counted
            hits.index_add_(0, cell, same.float())
            counts.index_add_(0, cell, counted.float())
    share = (hits / counts).tolist()  # 0/0: NaN
    return {f"{a}-{b}": share[a * n_members + b] for a in range(n_members) for b in range(a + 1, n_members)}


def per_goal_alignment(goal_index: torch.Tensor, goal_space: GoalSpace) -> dict[str, float]:
    """Per cooperative goal: share of the episodes where some agent holds it in which every agent holds it."""
    out = {}
    for g in goal_space.goal_set_indices("cooperative").tolist():
        holds = goal_index == g
        some = holds.any(-1)
        out[goal_space.names[g]] = float(holds.all(-1)[some].float().mean()) if some.any() else math.nan
    return out


def per_goal_share(goal_index: torch.Tensor, goal_space: GoalSpace) -> dict[str, float]:
    """Per goal: the share of the finished episodes' goals ``[E, N]`` (every agent's) that are it (NaN without an
    episode): what the agents practised, 1/G each under uniform sampling up to episode lengths (a goal solved
    quickly finishes more episodes), and how a learned sampler (learning progress, SPEC 4; SPEC 7) moves it."""
    if goal_index.numel() == 0:
        return {name: math.nan for name in goal_space.names}
    counts = torch.bincount(goal_index.reshape(-1).cpu(), minlength=len(goal_space.names)).double()
    return dict(zip(goal_space.names, (counts / goal_index.numel()).tolist()))


def per_goal_reward(goal_index: torch.Tensor, episode_reward: torch.Tensor, goal_space: GoalSpace) -> dict[str, float]:
    """Per goal: mean episode reward of the agents that held it (NaN when nobody did)."""
    out = {}
    for g, name in enumerate(goal_space.names):
        mask = goal_index == g
        out[name] = float(episode_reward[mask].mean()) if mask.any() else math.nan
    return out


def message_entropy(message: torch.Tensor) -> float:
    """Entropy (nats) of the empirical distribution of the episodes' messages (``[E, N]`` or ``[E]``)."""
    m = message if message.ndim == 1 else message[:, 0]
    m = m[m >= 0]
    if m.numel() == 0:
        return math.nan
    p = torch.bincount(m).float()
    p = p[p > 0] / m.numel()
    return float(-(p * p.log()).sum())


def normalized_reward(goal_index: torch.Tensor, episode_reward: torch.Tensor, goal_space: GoalSpace) -> float:
    """Mean group reward over mean best group reward of the episodes' goals."""
    best = goal_space.reward(goal_index).sum(-1).mean()
    return float(episode_reward.sum(-1).mean() / best)


def authors_constant(goal_space: GoalSpace, n_agents: int) -> float:
    """The authors' normaliser (SPEC 6): ``n_agents`` times the mean over the goals of ``goal_space`` of the best
    reward of one agent (1 cooperative, 1/beta individual). Two agents: 12/7 on 6 landmarks at beta 2, 1.5 on 3
    landmarks, 2 with cooperative goals only."""
    return float(n_agents * goal_space.rewards.double().mean())


def authors_normalized_reward(group_reward: torch.Tensor, episodes: torch.Tensor, constant: float) -> float:
    """The authors' measure (SPEC 6): the mean group reward of all episodes pooled across goals, over ``constant``.

    ``group_reward[g]``: the sum of the group rewards of goal g's counted episodes, ``episodes[g]``: their number;
    a goal with more episodes weighs more. NaN when no episode counted."""
    total = float(episodes.sum())
    return float(group_reward.sum()) / total / constant if total > 0 else math.nan


def training_measures(batch: TensorDictBase, goal_space: GoalSpace, prefix: str = "train/",
                      n_members: int | None = None, group: str = keys.AGENTS) -> dict[str, float]:
    """All SPEC 7 measures of a batch, named as in ``metrics.jsonl`` (``train/alignment``,
    ``train/goal/<bits>/alignment``, ``train/goal/<bits>/reward``, ``train/goal/<bits>/share``, ...);
    ``n_members``: with a population, its size (adds ``train/pair/<a>-<b>/alignment``)."""
    eps = finished_episodes(batch, group)
    out: dict[str, float] = {f"{prefix}episodes": float(eps.batch_size[0])}
    nan = math.nan
    goal, reward, some = eps.get("goal_index"), eps.get("episode_reward"), eps.batch_size[0] > 0
    out[f"{prefix}alignment"] = alignment(goal, goal_space)
    out[f"{prefix}reward"] = float(reward.sum(-1).mean()) if some else nan
    out[f"{prefix}reward_normalized"] = normalized_reward(goal, reward, goal_space) if some else nan
    out[f"{prefix}reward_normalized_authors"] = out[f"{prefix}reward"] / authors_constant(goal_space, eps.batch_size[1])
    lengths = eps.get("length", None)
    out[f"{prefix}episode_length"] = float(lengths[:, 0].float().mean()) if some and lengths is not None else nan
    out[f"{prefix}message_entropy"] = message_entropy(eps.get("message")) if "message" in eps.keys() else nan
    for name, value in per_goal_alignment(goal, goal_space).items():
        out[f"{prefix}goal/{name}/alignment"] = value
    for name, value in per_goal_reward(goal, reward, goal_space).items():
        out[f"{prefix}goal/{name}/reward"] = value
    for name, value in per_goal_share(goal, goal_space).items():
        out[f"{prefix}goal/{name}/share"] = value
    if n_members is not None:
        for name, value in pair_alignment(goal, eps.get("member"), goal_space, n_members).items():
            out[f"{prefix}pair/{name}/alignment"] = value
    return out
