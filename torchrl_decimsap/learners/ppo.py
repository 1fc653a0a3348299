"""PPO for goal-conditioned agents, assembled from TorchRL's multi-agent PPO losses (SPEC.md section 5).

- IPPO: :class:`~torchrl.objectives.multiagent.IPPOLoss`; CTDE: :class:`~torchrl.objectives.multiagent.MAPPOLoss`
  (the critic input decides which, see :mod:`.models`);
- advantages: :class:`~torchrl.objectives.value.MultiAgentGAE` on each agent's own reward and own end
  (``("agents", "reward" | "done" | "terminated")``), so an agent's return stops when its goal is achieved;
- an agent's steps after its own episode ended (its actions were nulled) are masked out of every loss term
  through TorchRL's ``loss_mask_key``, as RLlib drops a finished agent's samples, and out of the advantage
  standardisation (per batch and per agent, as RLlib standardises per batch) and the KL: the mask is the env's
  own ``("agents", "mask")`` at the root of each transition (True on the agent's live steps, the step on which
  it finishes included; :mod:`~torchrl_decimsap.transforms.goal_conditioning`);
- with stale batches (collected with the weights of one update before, :mod:`torchrl_decimsap.training.collection`),
  the decoupled objective of Hilton et al. (2021, "Batch size-invariance for policy optimization"): the clip and
  the KL are centred on the policy at the start of the update (the proximal policy, recomputed on the batch), and
  each advantage is weighted by proximal / behaviour probability of its action, so that the behaviour policy's
  age no longer eats into the trust region (``algorithm.decoupled``: auto = with stale batches only);
- optional adaptive KL penalty (the authors' RLlib setting: coefficient 0.2, target 0.01; x1.5 when the batch KL
  exceeds twice the target, x0.5 when under half of it), on top of the clipped objective;
- recurrent (GRU) networks (SPEC.md section 5, "Recurrent"; :mod:`.recurrent`) learn by back-propagation through
  time: the ``[B, T]`` batch is cut into chunks of ``sequence_length`` consecutive steps of one world (the last
  chunk of each world padded with masked steps when ``T`` is not a multiple), a minibatch is
  ``minibatch_size // sequence_length`` whole chunks (at least one), and the networks are unrolled over each chunk
  from the hidden states stored at its first step (zeroed at episode starts inside it); GAE's values come from
  the critic unrolled over the whole batch (:func:`~.recurrent.recurrent_values`). MLP networks learn from
  minibatches of single transitions;
- with a population (networks :class:`~.population_mlp.PopulationMLP`, one per member): advantages standardised
  per member (over the steps it played, whichever slot), Adam and gradient clipping per member
  (:mod:`.member_adam`), and at each minibatch only the members that played a live step of it are stepped, so a
  member that played nothing keeps its weights and its optimiser state. The loss stays TorchRL's mean over the
  minibatch's live steps, so a member's gradient is its own steps' gradient scaled by the share of the minibatch
  it played (the other members' data never enter it; their number of steps does), and an adaptive KL coefficient
  stays shared.
"""

from __future__ import annotations

from contextlib import contextmanager, nullcontext

import torch
from tensordict import TensorDict, TensorDictBase, is_tensor_collection
from torch import nn
from torchrl.modules import set_recurrent_mode
from torchrl.objectives import ValueEstimators
from torchrl.objectives.multiagent import IPPOLoss, MAPPOLoss

from .. import keys
from ..config import AlgorithmConfig, ModelConfig
from .action_head import action_head
from .member_adam import MemberAdam, clip_grad_norm_per_member
from .models import DISTRIBUTION_KEYS, LOGITS, STATE_VALUE
from .population_mlp import PopulationMLP
from .recurrent import RecurrentNet, recurrent_values
from .standardization import standardize, standardize_per_member

VALID = keys.AGENT_MASK
"""The loss mask ``[..., N]``: the env's ``("agents", "mask")``, True on the agent's live steps."""
ADVANTAGE = "advantage"
LOG_PROB = (keys.AGENTS, "action_log_prob")
OLD_LOGITS = (keys.AGENTS, "old_logits")
"""The old policy's normalised logits (``Categorical(logits=...).logits``), computed once per batch for the KL."""
OLD_PROBS = (keys.AGENTS, "old_probs")
"""Their probabilities (``Categorical(logits=...).probs``)."""


class _KLPenalty:
    """Mixin: remembers the new action distribution of the last forward for an exact KL to the old one."""

    def _log_weight(self, tensordict, adv_shape):
        out = super()._log_weight(tensordict, adv_shape=adv_shape)
        self.last_dist, self.last_kl_approx = out[1], out[2]
        return out


class IPPOKLLoss(_KLPenalty, IPPOLoss):
    pass


class MAPPOKLLoss(_KLPenalty, MAPPOLoss):
    pass


class PPOLearner(nn.Module):
    """Per-agent PPO: ``learn(batch)`` runs the epochs over one collected batch and returns its measures.

    Args:
        cfg: the algorithm settings.
        actor: the policy (a ``ProbabilisticActor`` writing ``("agents", "action")`` and its log-prob).
        critic: the value network writing ``("agents", "state_value")``.
        stale: the batches are collected with older weights than the learner's (``algorithm.decoupled=auto``
            then uses the decoupled objective).
        sequence_length: with recurrent networks, the steps of a chunk of back-propagation through time
            (``model.sequence_length``; ``None``: its default). Ignored for MLP networks.
    """

    def __init__(self, cfg: AlgorithmConfig, actor: nn.Module, critic: nn.Module, stale: bool = False,
                 sequence_length: int | None = None):
        super().__init__()
        self.cfg = cfg
        self.head = action_head(getattr(actor, "action_head", None))
        """The policy's action distribution (:mod:`.action_head`): the KL is exact for discrete actions, the
        sample estimate ``old - new`` log-probability for continuous ones."""
        self.recurrent = any(isinstance(m, RecurrentNet) for m in (*actor.modules(), *critic.modules()))
        self.sequence_length = ModelConfig.sequence_length if sequence_length is None else sequence_length
        if isinstance(self.sequence_length, bool) or not isinstance(self.sequence_length, int) \
                or self.sequence_length < 1:
            raise ValueError(f"sequence_length={sequence_length!r} is not allowed; allowed: an integer >= 1")
        self._recurrent_critic = critic if isinstance(critic, RecurrentNet) else None
        self.decoupled = cfg.decoupled == "always" or (cfg.decoupled == "auto" and stale)
        loss_cls = IPPOKLLoss if cfg.name == "ippo" else MAPPOKLLoss
        self.loss = loss_cls(
            actor, critic, clip_epsilon=cfg.clip_epsilon, entropy_coeff=cfg.entropy_coeff,
            entropy_bonus=cfg.entropy_coeff > 0, critic_coeff=cfg.critic_coeff,
            normalize_advantage=False,  # done here, per batch, over the valid steps only (see learn)
            loss_critic_type="l2",
        )
        self.loss.set_keys(
            reward=keys.REWARD, action=keys.ACTION, done=keys.AGENT_DONE, terminated=keys.AGENT_TERMINATED,
            value=STATE_VALUE, sample_log_prob=LOG_PROB,
        )
        self.loss.make_value_estimator(ValueEstimators.MAGAE, gamma=cfg.gamma, lmbda=cfg.gae_lambda)
        self.loss.loss_mask_key = VALID
        members = {m.n_members for m in (*actor.modules(), *critic.modules()) if isinstance(m, PopulationMLP)}
        self.n_members = members.pop() if members else None
        """A population's size (its networks are :class:`~.population_mlp.PopulationMLP`), else None."""
        if self.n_members is not None:  # routing sizes its block from the data, which torch.vmap cannot trace:
            self.loss.value_estimator.deactivate_vmap = True  # GAE calls the critic on root and next one by one
        if self.n_members is None:
            self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=cfg.lr)
        else:
            self.optimizer = MemberAdam(self.loss.parameters(), self.n_members, lr=cfg.lr)
        # What a minibatch needs: the networks' inputs, the loss's entries, and the old logits for the KL.
        # Gathering only these (not the whole batch, "next" included) is most of the cost of slicing a minibatch.
        used = [*actor.in_keys, *critic.in_keys, keys.ACTION, LOG_PROB, ADVANTAGE,
                self.loss.tensor_keys.value_target, VALID, *DISTRIBUTION_KEYS[self.head.kind]]
        self._minibatch_keys = list(dict.fromkeys(used))
        self.register_buffer("kl_coeff", torch.tensor(float(cfg.kl_coeff)))

    def load_state_dict(self, state_dict, strict: bool = True, assign: bool = False):
        """As torch's; a recurrent run's checkpoint from before 2026-12-15 also held the critic a second time
        under the value estimator (now never registered there), which is dropped."""
        state_dict = {k: v for k, v in state_dict.items() if not k.startswith(_STALE_COPY)}
        return super().load_state_dict(state_dict, strict=strict, assign=assign)

    def learn(self, batch: TensorDictBase, generator: torch.Generator | None = None) -> dict:
        """PPO epochs over ``batch`` (``[B, T]``); ``generator`` draws the minibatch order."""
        cfg = self.cfg
        if STATE_VALUE in batch.keys(True):  # a recurrent critic also ran during collection: recompute
            del batch[STATE_VALUE]
        with torch.no_grad():
            if self._recurrent_critic is not None:  # values unrolled over the batch's time dim
                recurrent_values(self._recurrent_critic, batch)
                with _from_stored_values(self.loss.value_estimator):
                    self.loss.value_estimator(batch)
            else:
                self.loss.value_estimator(batch, params=self.loss.critic_network_params.detach(),
                                          target_params=self.loss.target_critic_network_params)
        if cfg.normalize_advantage and self.n_members is not None:  # per member, over its live steps
            batch.set(ADVANTAGE, standardize_per_member(batch.get(ADVANTAGE), batch.get(VALID), batch.get(keys.MEMBER),
                                                        self.n_members))
        elif cfg.normalize_advantage:  # over the agents' live steps only
            batch.set(ADVANTAGE, standardize(batch.get(ADVANTAGE), batch.get(VALID)))
        if self.recurrent:  # minibatches of whole chunks [chunks, L], the networks unrolled over each
            flat = self._chunks(batch.select(*self._minibatch_keys))
            size = max(1, cfg.minibatch_size // flat.batch_size[1])
            mode = set_recurrent_mode(True)
        else:  # minibatches of single transitions
            flat = batch.select(*self._minibatch_keys).reshape(-1)
            size, mode = cfg.minibatch_size, nullcontext()
        with mode:
            return self._epochs(flat, size, generator)

    def _chunks(self, data: TensorDictBase) -> TensorDictBase:
        """``[B, T]`` -> ``[B * ceil(T / L), L]``: each world's steps cut into chunks of ``L = min(sequence_length,
        T)`` consecutive steps; a last chunk that ``T`` does not fill is padded with masked steps (zeros: not
        valid, no episode start), which come after the real ones and so change nothing in them."""
        b, t = data.batch_size
        length = min(self.sequence_length, t)
        pad = -t % length
        if pad:
            data = torch.cat([data, data[:, :pad].clone().zero_()], 1)
        return data.reshape(b * (t + pad) // length, length)

    def _epochs(self, flat: TensorDictBase, size: int, generator: torch.Generator | None) -> dict:
        """The epochs over ``flat`` (``[M]`` transitions or ``[M, L]`` chunks), minibatches of ``size`` of them."""
        cfg = self.cfg
        if self.decoupled:
            self._centre_on_proximal(flat)
        if self.head.discrete:
            flat = self._with_old_distribution(flat)
        n = flat.batch_size[0]
        sums: dict[str, float] = {}
        count, kls = 0, []
        for _ in range(cfg.epochs):
            order = torch.randperm(n, generator=generator,  # on the generator's device, then the data's
                                   device=None if generator is None else generator.device).to(flat.device)
            for start in range(0, n - size + 1, size):
                mb = self._minibatch(flat, order[start : start + size])
                out = self.loss(mb)
                loss = out["loss_objective"] + out["loss_critic"]
                if "loss_entropy" in out.keys():
                    loss = loss + out["loss_entropy"]
                kl = self._kl(mb)
                kls.append(float(kl.detach()))
                if self.kl_coeff > 0:
                    loss = loss + self.kl_coeff * kl
                self.optimizer.zero_grad()
                loss.backward()
                if self.n_members is not None:
                    self._member_step(mb)
                else:
                    if cfg.max_grad_norm:
                        nn.utils.clip_grad_norm_(self.loss.parameters(), cfg.max_grad_norm)
                    self.optimizer.step()
                for k in ("loss_objective", "loss_critic", "clip_fraction"):
                    sums[k] = sums.get(k, 0.0) + float(out[k].detach())
                count += 1
        mean_kl = sum(kls) / max(len(kls), 1)
        if self.kl_coeff > 0:  # RLlib's adaptive KL coefficient
            if mean_kl > 2 * cfg.kl_target:
                self.kl_coeff *= 1.5
            elif mean_kl < 0.5 * cfg.kl_target:
                self.kl_coeff *= 0.5
        out = {f"ppo/{k}": v / max(count, 1) for k, v in sums.items()}
        out.update({"ppo/kl": mean_kl, "ppo/kl_coeff": float(self.kl_coeff), "ppo/minibatches": count})
        return out

    def _member_step(self, mb: TensorDictBase) -> None:
        """Clip each member's gradient and step the members that played a live step of minibatch ``mb``."""
        if self.cfg.max_grad_norm:
            clip_grad_norm_per_member(self.loss.parameters(), self.cfg.max_grad_norm, self.n_members)
        live = mb.get(keys.MEMBER)[mb.get(VALID)]
        self.optimizer.step(torch.bincount(live.reshape(-1), minlength=self.n_members) > 0)

    @torch.no_grad()
    def _centre_on_proximal(self, flat: TensorDictBase) -> None:
        """The decoupled objective's inputs: log-probs and logits of the batch's actions under the current policy
        (the proximal one), and advantages times proximal / behaviour probability (1 on masked steps)."""
        actor = self.loss.actor_network
        inputs = flat.select(*actor.in_keys)
        proximal = actor.get_dist(inputs).log_prob(flat.get(keys.ACTION))
        weight = torch.where(flat.get(VALID), (proximal - flat.get(LOG_PROB)).exp(), torch.ones_like(proximal))
        flat.set(ADVANTAGE, flat.get(ADVANTAGE) * weight.reshape(flat.get(ADVANTAGE).shape))
        flat.set(LOG_PROB, proximal)
        for key in DISTRIBUTION_KEYS[self.head.kind]:
            flat.set(key, inputs.get(key))

    @staticmethod
    def _minibatch(flat: TensorDictBase, index: torch.Tensor) -> TensorDictBase:
        """``flat[index]`` (``index``: 1-d, along the first dim; nested batch sizes kept), gathered entry by entry
        with ``index_select``: the same tensors, at about a third of the cost of indexing the TensorDict."""
        source = {k: PPOLearner._minibatch(v, index) if is_tensor_collection(v) else v.index_select(0, index)
                  for k, v in flat.items()}
        return TensorDict(source, batch_size=[len(index), *flat.batch_size[1:]], device=flat.device)

    @staticmethod
    def _with_old_distribution(flat: TensorDictBase) -> TensorDictBase:
        """``flat`` with the old policy's normalised logits and probabilities in place of its raw logits: what
        ``Categorical(logits=mb[LOGITS])`` would compute at every minibatch, computed once for the batch (the
        normalisation and the softmax are per row, so each row's numbers are the same)."""
        old = torch.distributions.Categorical(logits=flat.get(LOGITS))
        return flat.exclude(LOGITS).set(OLD_LOGITS, old.logits).set(OLD_PROBS, old.probs)

    def _kl(self, mb: TensorDictBase) -> torch.Tensor:
        """Exact KL(old || new) of the agents' action distributions, over the valid steps.

        ``torch.distributions.kl_divergence`` of two ``Categorical`` (``_kl_categorical_categorical``), op for op,
        from the old distribution's numbers stored in ``mb`` (:meth:`_with_old_distribution`) and the new one the
        loss built (``last_dist``). Without a KL penalty the KL is only measured: no graph is built for it.
        Continuous actions (no closed form for TanhNormal): the mean over the valid steps of old minus new
        log-probability of the taken actions (the loss's ``kl_approx``).
        """
        if not self.head.discrete:
            with torch.set_grad_enabled(torch.is_grad_enabled() and bool(self.kl_coeff > 0)):
                kl = self.loss.last_kl_approx.reshape(mb.get(VALID).shape)
                valid = mb.get(VALID)
                return (kl * valid).sum() / valid.sum().clamp(min=1)
        new = self.loss.last_dist
        with torch.set_grad_enabled(torch.is_grad_enabled() and bool(self.kl_coeff > 0)):
            old_probs = mb.get(OLD_PROBS)
            t = old_probs * (mb.get(OLD_LOGITS) - new.logits)
            t[(new.probs == 0).expand_as(t)] = float("inf")
            t[(old_probs == 0).expand_as(t)] = 0
            kl = t.sum(-1)
            valid = mb.get(VALID).reshape(kl.shape)
            return (kl * valid).sum() / valid.sum().clamp(min=1)


_STALE_COPY = "loss._value_estimator.value_network."


@contextmanager
def _from_stored_values(estimator):
    """GAE from the values already in the batch (its value network set aside meanwhile)."""
    net = estimator.value_network
    estimator.__dict__["value_network"] = None  # where torchrl keeps it: set as an attribute, torch would register
    try:  # the network as the estimator's submodule, and every later checkpoint would carry it twice
        yield estimator
    finally:
        estimator.__dict__["value_network"] = net
