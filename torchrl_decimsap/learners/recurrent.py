"""Recurrent (GRU) actor and critic, one GRU per agent, all agents in one batched call (SPEC.md section 5).

Each network is a per-agent GRU cell (weights stacked over agents, applied with ``einsum``) followed by a
per-agent linear head. The hidden state travels in the data like TorchRL's own recurrent modules do: the
module reads ``("agents", "<name>_hidden")`` and ``"is_init"`` (:class:`~torchrl.envs.InitTracker`; the state is
zeroed at episode starts) and writes the new state to ``("next", "agents", "<name>_hidden")``;
:func:`recurrent_primers` declares the states so that the env resets them.

Two modes, chosen as TorchRL's ``GRUModule`` is, with :class:`~torchrl.modules.set_recurrent_mode`:

- step mode (the default: collection, evaluation): one step per call, input ``[..., N, I]`` with no time dim;
- sequence mode (``with set_recurrent_mode(True)``: learning): the tensordict's last batch dim is time. The GRU
  is unrolled over it from the hidden state stored at the first step, the state zeroed wherever ``is_init`` is
  set (episodes restart inside a sequence), so gradients flow back through the whole sequence.

Training is back-propagation through time over chunks (:class:`~torchrl_decimsap.learners.ppo.PPOLearner`):
the collected ``[B, T]`` batch is cut into chunks of ``model.sequence_length`` consecutive steps and the
minibatches are sets of whole chunks, each unrolled from its stored first state (R2D2's "stored state"; the
recipe of TorchRL's recurrent examples). GAE's values come from the critic unrolled over the batch's whole time
dim (:func:`recurrent_values`). The paper found recurrence of little help on its tasks (appendix "recurrent
policies"); tests/test_recurrent_memory.py checks on a task that needs memory that this GRU learns it.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.data import Composite, Unbounded
from torchrl.envs import TensorDictPrimer
from torchrl.modules import recurrent_mode, set_recurrent_mode

from .. import keys

IS_INIT = "is_init"


def hidden_key(name: str) -> tuple[str, str]:
    return (keys.AGENTS, f"{name}_hidden")


class MultiAgentGRUCell(nn.Module):
    """``n_agents`` independent GRU cells: ``[..., N, I]``, ``[..., N, H]`` -> ``[..., N, H]``.

    ``forward(x, h) == recur(input_gates(x), h)``: the input projection does not depend on the state, so a
    sequence computes it for all its steps in one call and loops over time only for :meth:`recur`.
    """

    def __init__(self, n_agents: int, n_in: int, hidden: int, device=None):
        super().__init__()
        k = 1 / math.sqrt(hidden)
        shape = lambda *s: torch.empty(n_agents, *s, device=device).uniform_(-k, k)  # noqa: E731
        self.w_ih, self.w_hh = nn.Parameter(shape(3 * hidden, n_in)), nn.Parameter(shape(3 * hidden, hidden))
        self.b_ih, self.b_hh = nn.Parameter(shape(3 * hidden)), nn.Parameter(shape(3 * hidden))

    def input_gates(self, x: torch.Tensor) -> torch.Tensor:
        """``[..., N, I] -> [..., N, 3H]``."""
        return torch.einsum("...ni,nhi->...nh", x, self.w_ih) + self.b_ih

    def recur(self, gi: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        """One step from the input gates ``[..., N, 3H]`` and the state ``[..., N, H]``."""
        gh = torch.einsum("...ni,nhi->...nh", h, self.w_hh) + self.b_hh
        ir, iz, in_ = gi.chunk(3, -1)
        hr, hz, hn = gh.chunk(3, -1)
        r, z = torch.sigmoid(ir + hr), torch.sigmoid(iz + hz)
        n = torch.tanh(in_ + r * hn)
        return (1 - z) * n + z * h

    def forward(self, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        return self.recur(self.input_gates(x), h)

    def unroll(self, x: torch.Tensor, h: torch.Tensor, init: torch.Tensor | None = None) -> torch.Tensor:
        """The states after each step of ``x [..., T, N, I]`` from ``h [..., N, H]`` (the state before step 0),
        zeroed before every step where ``init [..., T]`` is True: ``[..., T, N, H]``."""
        gates = self.input_gates(x).unbind(-3)  # one backward for all steps (indexing step t would cost T)
        keep = [None] * len(gates) if init is None else (~init).to(h.dtype)[..., None, None].unbind(-3)
        states = []
        for gi, k in zip(gates, keep):
            if k is not None:
                h = h * k
            h = self.recur(gi, h)
            states.append(h)
        return torch.stack(states, -3)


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
    """GRU + linear head per agent, reading and writing its hidden state in the tensordict.

    Step mode (default): ``td`` is ``[*B]``, its input ``[*B, N, I]``. Sequence mode (inside
    ``torchrl.modules.set_recurrent_mode(True)``): ``td`` is ``[*B, T]`` with time last; the outputs at every
    step and the states after every step (``("next", "agents", "<name>_hidden")``) are written.
    """

    def __init__(self, name: str, in_key, out_key, n_agents: int, n_in: int, n_out: int, hidden: int, device=None):
        super().__init__()
        self.hidden_key = hidden_key(name)
        self.in_key, self.out_key, self.hidden = in_key, out_key, hidden
        self.in_keys = [in_key, self.hidden_key, IS_INIT]
        self.out_keys = [out_key, ("next", *self.hidden_key)]
        self.cell = MultiAgentGRUCell(n_agents, n_in, hidden, device)
        self.head = MultiAgentLinear(n_agents, hidden, n_out, device)

    @property
    def sequence_mode(self) -> bool:
        return bool(recurrent_mode())

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        x = td.get(self.in_key)
        h = td.get(self.hidden_key, None)
        init = td.get(IS_INIT, None)  # [..., 1] at the root
        if self.sequence_mode:
            if td.batch_dims < 1:
                raise ValueError("RecurrentNet in sequence mode (set_recurrent_mode(True)) needs a tensordict whose "
                                 f"last batch dim is time; got batch_size={tuple(td.batch_size)}")
            h0 = x.new_zeros(*x.shape[:-3], x.shape[-2], self.hidden) if h is None else h[..., 0, :, :]
            h = self.cell.unroll(x, h0, None if init is None else init.squeeze(-1))
        else:
            if h is None:
                h = torch.zeros(*x.shape[:-1], self.hidden, device=x.device)
            if init is not None:  # [..., 1] -> [..., N, H]
                h = torch.where(init.unsqueeze(-1).expand_as(h), torch.zeros_like(h), h)
            h = self.cell(x, h)
        td.set(self.out_key, self.head(h))
        td.set(("next", *self.hidden_key), h)
        return td


@torch.no_grad()
def recurrent_values(net: RecurrentNet, batch: TensorDictBase) -> None:
    """GAE's inputs from a recurrent critic: ``net``'s outputs over ``batch`` (``[B, T]``, time last) unrolled
    from the state stored at its first step (resets at ``is_init``), at the root, and under ``"next"`` the outputs
    on the next observations from each step's new state (the value a truncated episode bootstraps from).

    A step-by-step evaluation of ``batch["next"]`` from the stored states would use the collection's (older)
    states, and one unrolled over ``batch["next"]`` would carry the state across episode ends.
    """
    seq = batch.select(*[k for k in net.in_keys if k in batch.keys(True)])
    with set_recurrent_mode(True):
        net(seq)
    nxt = batch.get("next")
    step = TensorDict({net.in_key: nxt.get(net.in_key), net.hidden_key: seq.get(("next", *net.hidden_key))},
                      batch_size=batch.batch_size)
    with set_recurrent_mode(False):
        net(step)
    batch.set(net.out_key, seq.get(net.out_key))
    nxt.set(net.out_key, step.get(net.out_key))


def recurrent_primers(num_envs: int, n_agents: int, hidden: int, names=("actor", "critic")) -> TensorDictPrimer:
    """Declares the hidden states (zeros at every reset) so that envs and collectors carry them."""
    spec = Composite(
        {keys.AGENTS: Composite({f"{n}_hidden": Unbounded((num_envs, n_agents, hidden)) for n in names},
                                shape=(num_envs, n_agents))},
        shape=(num_envs,),
    )
    return TensorDictPrimer(spec, reset_key="_reset")
