"""Recurrent (GRU) actor and critic, one GRU per agent, all agents in one batched call (SPEC.md section 5).

Each network is a per-agent GRU cell (weights stacked over agents, applied with ``einsum``) followed by a
per-agent linear head. The hidden state travels in the data like TorchRL's own recurrent modules do: the
module reads ``("agents", "<name>_hidden")`` and ``"is_init"`` (:class:`~torchrl.envs.InitTracker`; the state is
zeroed at episode starts) and writes the new state to ``("next", "agents", "<name>_hidden")``;
:func:`recurrent_primers` declares the states so that the env resets them.

Training uses the hidden states stored during collection (a one-step truncation of back-propagation through
time): minibatches can then be any set of transitions, as for the MLP. This is cheaper and simpler than
replaying whole sequences, and weaker at learning long memories; the paper found recurrence of little help
on these tasks (appendix "recurrent policies").
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.data import Composite, Unbounded
from torchrl.envs import TensorDictPrimer

from .. import keys

IS_INIT = "is_init"


def hidden_key(name: str) -> tuple[str, str]:
    return (keys.AGENTS, f"{name}_hidden")


class MultiAgentGRUCell(nn.Module):
    """``n_agents`` independent GRU cells: ``[..., N, I]``, ``[..., N, H]`` -> ``[..., N, H]``."""

    def __init__(self, n_agents: int, n_in: int, hidden: int, device=None):
        super().__init__()
        k = 1 / math.sqrt(hidden)
        shape = lambda *s: torch.empty(n_agents, *s, device=device).uniform_(-k, k)  # noqa: E731
        self.w_ih, self.w_hh = nn.Parameter(shape(3 * hidden, n_in)), nn.Parameter(shape(3 * hidden, hidden))
        self.b_ih, self.b_hh = nn.Parameter(shape(3 * hidden)), nn.Parameter(shape(3 * hidden))

    def forward(self, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        gi = torch.einsum("...ni,nhi->...nh", x, self.w_ih) + self.b_ih
        gh = torch.einsum("...ni,nhi->...nh", h, self.w_hh) + self.b_hh
        ir, iz, in_ = gi.chunk(3, -1)
        hr, hz, hn = gh.chunk(3, -1)
        r, z = torch.sigmoid(ir + hr), torch.sigmoid(iz + hz)
        n = torch.tanh(in_ + r * hn)
        return (1 - z) * n + z * h


class MultiAgentLinear(nn.Module):
    """Per-agent linear layer ``[..., N, I] -> [..., N, O]``."""

    def __init__(self, n_agents: int, n_in: int, n_out: int, device=None):
        super().__init__()
        k = 1 / math.sqrt(n_in)
        self.weight = nn.Parameter(torch.empty(n_agents, n_out, n_in, device=device).uniform_(-k, k))
        self.bias = nn.Parameter(torch.empty(n_agents, n_out, device=device).uniform_(-k, k))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.einsum("...ni,noi->...no", x, self.weight) + self.bias


class RecurrentNet(TensorDictModuleBase):
    """GRU + linear head per agent, reading and writing its hidden state in the tensordict."""

    def __init__(self, name: str, in_key, out_key, n_agents: int, n_in: int, n_out: int, hidden: int, device=None):
        super().__init__()
        self.hidden_key = hidden_key(name)
        self.in_key, self.out_key, self.hidden = in_key, out_key, hidden
        self.in_keys = [in_key, self.hidden_key, IS_INIT]
        self.out_keys = [out_key, ("next", *self.hidden_key)]
        self.cell = MultiAgentGRUCell(n_agents, n_in, hidden, device)
        self.head = MultiAgentLinear(n_agents, hidden, n_out, device)

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        x = td.get(self.in_key)
        h = td.get(self.hidden_key, None)
        if h is None:
            h = torch.zeros(*x.shape[:-1], self.hidden, device=x.device)
        init = td.get(IS_INIT, None)
        if init is not None:  # [..., 1] at the root -> [..., N, H]
            h = torch.where(init.unsqueeze(-1).expand_as(h), torch.zeros_like(h), h)
        h = self.cell(x, h)
        td.set(self.out_key, self.head(h))
        td.set(("next", *self.hidden_key), h)
        return td


def recurrent_primers(num_envs: int, n_agents: int, hidden: int, names=("actor", "critic")) -> TensorDictPrimer:
    """Declares the hidden states (zeros at every reset) so that envs and collectors carry them."""
    spec = Composite(
        {keys.AGENTS: Composite({f"{n}_hidden": Unbounded((num_envs, n_agents, hidden)) for n in names},
                                shape=(num_envs, n_agents))},
        shape=(num_envs,),
    )
    return TensorDictPrimer(spec, reset_key="_reset")
