"""Actor and critic networks (SPEC.md section 5): one set of networks per agent, no parameter sharing.

All agents are evaluated in one batched call (:class:`~torchrl.modules.MultiAgentMLP` with
``share_params=False`` stacks the agents' weights and vmaps over them). Separate actor and critic networks,
tanh activations by default.

Critic inputs per algorithm (``("agents", "critic_input")`` is built by :func:`add_critic_inputs`):

- ``ippo``: the agent's own observation (its goal included);
- ``mappo`` (CTDE): all agents' observations (goals included) and the other agents' actions (one-hot);
- ``mappo_local``: the agent's own observation (its goal included) and the other agents' goals: the paper's CTDE
  variant "conditioned on both goals but on an individual's state" (appendix "Analysis of CTDE"). Not its own
  action, which SPEC 5's wording names: a critic that reads the agent's own action is Q(s, a), and as PPO's
  baseline it cancels that action's advantage, so nothing is learned (measured: RESULTS.md, study e').

No critic reads the agent's own action (``tests/test_ctde_critics.py``).

With a population (``population=P``) every member has its own actor and critic: the networks are
:class:`~.population_mlp.PopulationMLP` (P stacked MLPs) that also read ``("agents", "member")`` and route every
slot to its member's weights; the critics' inputs are the same (a CTDE critic sees the arena's agents).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import MultiAgentMLP, OneHotCategorical, ProbabilisticActor, TanhNormal

from .. import keys
from ..agent_index import other_agents_index
from .action_head import ActionHead, action_head
from .agent_mlp import AgentMLP
from .population_mlp import PopulationMLP
from .recurrent import RecurrentNet

CRITIC_INPUT = (keys.AGENTS, "critic_input")
STATE_VALUE = (keys.AGENTS, "state_value")
LOGITS = (keys.AGENTS, "logits")
PARAMS = (keys.AGENTS, "policy_params")
LOC = (keys.AGENTS, "loc")
SCALE = (keys.AGENTS, "scale")
DISTRIBUTION_KEYS = {"categorical": (LOGITS,), "onehot": (LOGITS,), "tanh_normal": (LOC, SCALE)}
"""The keys of the action distribution's parameters, per :class:`~.action_head.ActionHead` kind."""
ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}


def _mlp(n_in: int, n_out: int, n_agents: int, hidden: int, layers: int, activation: str, device) -> MultiAgentMLP:
    return AgentMLP(
        n_agent_inputs=n_in, n_agent_outputs=n_out, n_agents=n_agents, centralized=False, share_params=False,
        depth=layers, num_cells=hidden, activation_class=ACTIVATIONS[activation], device=device,
    )


def _net(in_key, out_key, n_in: int, n_out: int, n_agents: int, hidden: int, layers: int, activation: str, device,
         population: int | None) -> TensorDictModule:
    """The per-agent MLP from ``in_key`` to ``out_key``; with a ``population``, one per member, routed by
    ``("agents", "member")``."""
    if population is None:
        return TensorDictModule(_mlp(n_in, n_out, n_agents, hidden, layers, activation, device), in_keys=[in_key],
                                out_keys=[out_key])
    net = PopulationMLP(population, n_agent_inputs=n_in, n_agent_outputs=n_out, depth=layers, num_cells=hidden,
                        activation_class=ACTIVATIONS[activation], device=device)
    return TensorDictModule(net, in_keys=[in_key, keys.MEMBER], out_keys=[out_key])


def _no_recurrent_population(model: str, population: int | None) -> None:
    if model == "gru" and population is not None:
        raise ValueError("a population with model=gru is not supported yet; allowed with a population: model=mlp")


def make_actor(obs_dim: int, n_agents: int, hidden: int = 64, layers: int = 2, activation: str = "tanh",
               device="cpu", model: str = "mlp", population: int | None = None,
               action_spec=None) -> ProbabilisticActor:
    """A policy from ``("agents", "observation")`` (``model``: mlp or gru; ``population``: one policy per member,
    mlp only) whose distribution follows ``action_spec`` (:func:`~.action_head.action_head`: categorical over the
    spec's actions, one-hot, or TanhNormal in a Bounded spec's bounds; ``None``: Cooperative Landmarks' 9
    actions). The actor keeps its :class:`~.action_head.ActionHead` as ``actor.action_head``."""
    _no_recurrent_population(model, population)
    head = action_head(action_spec, n_agents)
    out = LOGITS if head.discrete else PARAMS
    if model == "gru":
        if not head.discrete:
            raise ValueError("model=gru supports discrete actions only; allowed with continuous actions: model=mlp")
        net = RecurrentNet("actor", keys.OBSERVATION, out, n_agents, obs_dim, head.net_outputs, hidden, device)
    else:
        net = _net(keys.OBSERVATION, out, obs_dim, head.net_outputs, n_agents, hidden, layers, activation, device,
                   population)
    if head.discrete:
        dist = torch.distributions.Categorical if head.kind == "categorical" else OneHotCategorical
        actor = ProbabilisticActor(
            net, in_keys={"logits": LOGITS}, out_keys=[keys.ACTION], distribution_class=dist,
            return_log_prob=True, log_prob_key=(keys.AGENTS, "action_log_prob"),
        )
    else:
        split = TensorDictModule(NormalParamExtractor(), in_keys=[PARAMS], out_keys=[LOC, SCALE])
        actor = ProbabilisticActor(
            TensorDictSequential(net, split), in_keys={"loc": LOC, "scale": SCALE}, out_keys=[keys.ACTION],
            distribution_class=TanhNormal,
            distribution_kwargs={"low": torch.tensor(head.low, device=device),
                                 "high": torch.tensor(head.high, device=device)},
            return_log_prob=True, log_prob_key=(keys.AGENTS, "action_log_prob"),
        )
    actor.action_head = head
    return actor


def critic_input_size(algorithm: str, obs_dim: int, n_agents: int, goal_dim: int,
                      head: ActionHead | None = None) -> int:
    if algorithm == "ippo":
        return obs_dim
    if algorithm == "mappo":
        return n_agents * obs_dim + (n_agents - 1) * action_head(head).critic_width
    if algorithm == "mappo_local":
        return obs_dim + (n_agents - 1) * goal_dim
    raise ValueError(f"unknown algorithm {algorithm!r}; allowed: ['ippo', 'mappo', 'mappo_local']")


def make_critic(algorithm: str, obs_dim: int, n_agents: int, goal_dim: int, hidden: int = 64, layers: int = 2,
                activation: str = "tanh", device="cpu", model: str = "mlp",
                population: int | None = None, action_spec=None) -> TensorDictModule:
    """A per-agent value network writing ``("agents", "state_value")`` (``model``: mlp or gru; ``population``:
    one critic per member, mlp only). ``goal_dim``: the goals' width L (the targets); ``action_spec``: the
    env's, for a CTDE critic's view of the other agents' actions (``None``: Cooperative Landmarks')."""
    _no_recurrent_population(model, population)
    n_in = critic_input_size(algorithm, obs_dim, n_agents, goal_dim, action_head(action_spec, n_agents))
    in_key = keys.OBSERVATION if algorithm == "ippo" else CRITIC_INPUT
    if model == "gru":
        return RecurrentNet("critic", in_key, STATE_VALUE, n_agents, n_in, 1, hidden, device)
    return _net(in_key, STATE_VALUE, n_in, 1, n_agents, hidden, layers, activation, device, population)


def critic_features(algorithm: str, obs: torch.Tensor, action: torch.Tensor, goal: torch.Tensor,
                    head: ActionHead | None = None) -> torch.Tensor:
    """``[..., N, F]`` critic input from observations ``[..., N, D]``, actions (``[..., N]`` indices, or
    ``[..., N, A]`` one-hot or continuous, per ``head``; ``None``: Cooperative Landmarks') and goals ``[..., N, L]``."""
    n = obs.shape[-2]
    others = other_agents_index(n).to(obs.device)
    onehot = action_head(head).critic_encoding(action, obs.dtype) if algorithm == "mappo" else None
    if algorithm == "mappo":
        everyone = obs.flatten(-2).unsqueeze(-2).expand(*obs.shape[:-1], n * obs.shape[-1])
        return torch.cat([everyone, onehot[..., others, :].flatten(-2)], -1)
    return torch.cat([obs, goal[..., others, :].flatten(-2)], -1)


def critic_input_module(algorithm: str, head: ActionHead | None = None) -> TensorDictModule | None:
    """The module writing ``("agents", "critic_input")`` from observations, actions and goals (CTDE only);
    ``head``: the actor's :class:`~.action_head.ActionHead` (``None``: Cooperative Landmarks' actions)."""
    if algorithm == "ippo":
        return None
    head = action_head(head)
    return TensorDictModule(lambda obs, action, goal: critic_features(algorithm, obs, action, goal, head),
                            in_keys=[keys.OBSERVATION, keys.ACTION, keys.GOAL], out_keys=[CRITIC_INPUT])


def add_critic_inputs(algorithm: str, batch: TensorDictBase, actor: nn.Module) -> None:
    """Write ``("agents", "critic_input")`` at the root and under ``"next"`` of a collected batch (CTDE only).

    The next step's actions come from the policy evaluated on the next observations, so bootstrapping at batch
    ends and truncations sees an action too.
    """
    features = critic_input_module(algorithm, getattr(actor, "action_head", None))
    if features is None:
        return
    nxt = batch.get("next")
    with torch.no_grad():
        policy_in = nxt.select(*[k for k in actor.in_keys if k in nxt.keys(True)]).clone()
        nxt.set(keys.ACTION, actor(policy_in).get(keys.ACTION))
    features(batch)
    features(nxt)
    del nxt[keys.ACTION]
