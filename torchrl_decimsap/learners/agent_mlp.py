"""``AgentMLP``: TorchRL's per-agent ``MultiAgentMLP``, evaluated with one batched matmul per layer."""

from __future__ import annotations

import torch
from torch import nn
from torchrl.modules import MultiAgentMLP


class AgentMLP(MultiAgentMLP):
    """TorchRL's ``MultiAgentMLP`` (per-agent weights, not centralized), evaluated without ``torch.vmap``.

    The parameters, their layout and initialisation are ``MultiAgentMLP``'s. Each linear layer runs as one
    ``bmm`` over the agents followed by the bias, which is what ``vmap`` lowers ``nn.Linear`` to, so
    outputs and gradients are bitwise those of ``MultiAgentMLP.forward`` (tests/test_learners.py); what goes is
    vmap's per-call overhead (about 0.3 ms, paid by the policy at every collected step).
    """

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        if self.share_params or self.centralized:
            return super().forward(*inputs)
        x = torch.cat(inputs, -1) if len(inputs) > 1 else inputs[0]
        self._pre_forward_check(x)
        lead = x.shape[:-2]
        h = self.stacked(x.movedim(-2, 0).reshape(self.n_agents, -1, x.shape[-1]))  # [N, batch, features]
        return h.reshape(self.n_agents, *lead, h.shape[-1]).movedim(0, -2)

    def stacked(self, h: torch.Tensor) -> torch.Tensor:
        """The layers on ``[N, batch, features]``: network n on block n, one ``bmm`` per linear layer."""
        for name, layer in self._empty_net.named_children():
            if isinstance(layer, nn.Linear):
                h = torch.bmm(h, self.params.get((name, "weight")).mT)
                bias = self.params.get((name, "bias"), None)
                if bias is not None:
                    h = h + bias.unsqueeze(1)
            else:  # activations: no parameters
                h = layer(h)
        return h


__all__ = ["AgentMLP"]
