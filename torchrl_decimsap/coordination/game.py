"""The Goal-coordination game (GCG), the paper's Algorithm 1 (SPEC.md section 4; paper section 4.3).

Every agent n holds a matrix ``C_n`` of shape G x M (goals x messages), zeros at the start. Per episode a leader
is drawn uniformly; it draws its goal ``g_l`` from its own goal sampler and a message
``m ~ softmax(C_l[g_l, :] / T)``; every follower f draws its goal ``g_f ~ softmax(C_f[:, m] / T)`` from its
**own** matrix (Algorithm 1 writes ``C_l`` there: a typo). The policies never see the message.

Learning, from the agents' own rewards only: over a group of finished training episodes, each agent sums its
episode reward per cell ``[its goal, the message]`` and counts the episodes per cell, then
``C_n <- (1 - alpha) C_n + alpha * sum / count`` for every cell, where a cell without data reads 0 and so
decays toward 0 (the authors' reading of 0/0); ``keep_unvisited=True`` leaves cells without data unchanged.
Schedules (SPEC 9), both run by :meth:`update` from a batch's finished episodes alone, without a learner:
``"split"`` (the default: it reproduces the paper, docs/RESULTS.md) draws the episodes into ``groups`` random
groups, ``epochs`` times, one update per group, which is what the authors' per-PPO-minibatch update did (the
training app sets ``groups`` and ``epochs`` to the learner's minibatches per epoch and epochs); ``"batch"`` is
one update per batch, as the paper's Algorithm 1 is written.

With a population (``n_members`` > the ``n_agents`` slots, :mod:`torchrl_decimsap.population`) every member
holds its own matrix; the leader is one of the slots, drawn uniformly, the message comes from the matrix of the
member in that slot, each follower decodes it with its own member's matrix, and each member's matrix learns
only from the episodes it played: an update over a group of episodes changes the matrices of the members that
played one of them (their cells without data decaying as above) and leaves the others' as they are. The game's measures then run over every ordered pair of members, and the
lexicon's sharedness says how far one convention has spread through the population (:meth:`lexicon`).

Beyond the paper (an option, off by default): ``initial_value`` starts every cell at that value instead of 0.
Above every reward (e.g. 1 with ``keep_unvisited=True``) it is optimistic: a cell keeps its value until its
owner plays it, so the softmax tries every message and every reading before it settles (a game that keeps
exploring). With the authors' decay (``keep_unvisited=False``) it changes nothing: every cell
moves as ``(1 - alpha) C + alpha * mean``, so a uniform start only adds one constant to every cell, which the
softmaxes ignore.

With M smaller than the number of goals some goals cannot get a message of their own and the game can
deadlock below full alignment (SPEC 8: M = 21 with 21 goals already does).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from ..goals import GoalSpace
from ..samplers import GoalSampler
from ..validation import setting
from .strategies import Assignment, CoordinationStrategy, StrategyConfig

SCHEDULES = ("split", "batch")


class GoalCoordinationGame(CoordinationStrategy):
    """A leader's learned message tells the followers which goal to take.

    Args:
        goal_space, n_agents: the goals and the number of agents (any number: the message reaches every follower).
        messages: M, the number of messages (default 30).
        temperature: T of the softmaxes (default 1/30).
        alpha: step size of the matrix update, in (0, 1] (default 0.1).
        keep_unvisited: keep the value of cells without data in an update instead of decaying them.
        schedule: ``"split"`` (``epochs`` x ``groups`` updates per batch over random groups of its finished
            episodes, the authors' code) or ``"batch"`` (one update per batch, the paper's written rule).
        groups, epochs: the split schedule's groups per epoch and epochs (default 4 x 4, as the default PPO's
            4 minibatches x 4 epochs).
        n_members: with a population, its size (one matrix per member); ``None``: one matrix per agent.
        initial_value: every cell's value at the start (default 0, the paper's; beyond the paper, see above).
    """

    def __init__(
        self,
        goal_space: GoalSpace,
        n_agents: int,
        messages: int = 30,
        temperature: float = 1 / 30,
        alpha: float = 0.1,
        keep_unvisited: bool = False,
        schedule: str = "split",
        groups: int = 4,
        epochs: int = 4,
        n_members: int | None = None,
        initial_value: float = 0.0,
    ):
        super().__init__(goal_space, n_agents, n_members)
        if int(messages) != messages or messages < 1:
            raise ValueError(f"gcg: messages (M) must be an integer >= 1, got {messages}")
        if not temperature > 0:
            raise ValueError(f"gcg: temperature (T) must be > 0, got {temperature}")
        if not 0 < alpha <= 1:
            raise ValueError(f"gcg: alpha must be in (0, 1], got {alpha}")
        if schedule not in SCHEDULES:
            raise ValueError(f"gcg: unknown schedule {schedule!r}; allowed: {list(SCHEDULES)}")
        if int(groups) != groups or groups < 1 or int(epochs) != epochs or epochs < 1:
            raise ValueError(f"gcg: groups and epochs must be integers >= 1, got {groups} and {epochs}")
        if not math.isfinite(initial_value):
            raise ValueError(f"gcg: initial_value must be a finite number, got {initial_value}")
        if n_agents < 2:
            raise ValueError(f"gcg needs at least 2 agents (a leader and a follower), got {n_agents}")
        if messages < goal_space.n_goals:
            warnings.warn(
                f"gcg: {messages} messages for {goal_space.n_goals} goals; with fewer messages than goals the game "
                "can deadlock below full alignment (SPEC 8)",
                stacklevel=2,
            )
        self.messages, self.temperature, self.alpha = int(messages), float(temperature), float(alpha)
        self.keep_unvisited, self.schedule = keep_unvisited, schedule
        self.groups, self.epochs = int(groups), int(epochs)
        self.initial_value = float(initial_value)
        self.register_buffer("matrices", torch.full((self.n_members, goal_space.n_goals, self.messages),
                                                    self.initial_value))

    def assign(self, count: int, sampler: GoalSampler, generator: torch.Generator,
               members: torch.Tensor | None = None) -> Assignment:
        N, G = self.n_agents, self.goal_space.n_goals
        leader = torch.randint(N, (count,), generator=generator, device=generator.device)  # the leader's slot
        who = leader if members is None else members.gather(1, leader.unsqueeze(-1)).squeeze(-1)  # its learner
        leader_goal = sampler.sample_for(who, generator)
        rows = self.matrices[who, leader_goal]  # [R, M]
        message = torch.multinomial(torch.softmax(rows / self.temperature, -1), 1, generator=generator).squeeze(-1)
        if members is None:  # [R, N, G]: every agent decodes with its own matrix
            cols = self.matrices[:, :, message].permute(2, 0, 1)
        else:  # every slot with the matrix of its member
            cols = self.matrices[members, :, message.unsqueeze(-1).expand_as(members)]
        decoded = torch.multinomial(
            torch.softmax(cols / self.temperature, -1).reshape(-1, G), 1, generator=generator
        ).reshape(count, N)
        is_leader = torch.arange(N, device=leader.device) == leader.unsqueeze(-1)
        goal = torch.where(is_leader, leader_goal.unsqueeze(-1), decoded)
        return Assignment(goal, message.unsqueeze(-1).expand(count, N).clone(), is_leader)

    def update(self, episodes: TensorDictBase, generator: torch.Generator | None = None) -> None:
        """Learn from a batch's finished episodes ``[E, N]`` with the schedule (``generator`` draws the groups)."""
        if self.schedule == "batch":
            self.update_once(episodes)
            return
        E = episodes.batch_size[0]
        for _ in range(self.epochs):
            order = torch.randperm(E, generator=generator, device=_device(generator, self.matrices))
            for group in torch.tensor_split(order, self.groups):
                self.update_once(episodes[group])

    def update_once(self, episodes: TensorDictBase) -> None:
        """One matrix update from finished episodes ``[E, N]`` (those with a message). With a population only the
        members that played one of these episodes update (the decay of cells without data included); the others
        keep their matrices, as their networks keep their weights."""
        message = episodes.get("message")
        played = message[:, 0] >= 0
        if not played.any():
            if not self.keep_unvisited and not self.population:
                self.matrices.mul_(1 - self.alpha)
            return
        goal = episodes.get("goal_index")[played]
        message = message[played]
        reward = episodes.get("episode_reward")[played].reshape(goal.shape).to(self.matrices.dtype)
        N, G, M = self.matrices.shape  # N: the matrices' owners (agents, or a population's members)
        owner = episodes.get("member")[played] if self.population else torch.arange(goal.shape[-1], device=goal.device).unsqueeze(0)
        cell = owner * (G * M) + goal * M + message  # [E, slots] flat cells
        sums = self.matrices.new_zeros(N * G * M).index_add_(0, cell.reshape(-1), reward.reshape(-1)).view(N, G, M)
        counts = self.matrices.new_zeros(N * G * M).index_add_(0, cell.reshape(-1), self.matrices.new_ones(cell.numel())).view(N, G, M)
        mean = sums / counts.clamp(min=1)
        updated = (1 - self.alpha) * self.matrices + self.alpha * mean
        if self.keep_unvisited:
            updated = torch.where(counts > 0, updated, self.matrices)
        elif self.population:  # a member absent from these episodes learns nothing from them
            present = torch.bincount(owner.reshape(-1), minlength=N) > 0
            updated = torch.where(present[:, None, None], updated, self.matrices)
        self.matrices.copy_(updated)

    # ---------------------------------------------------------------------------------------- measures
    def decoded(self) -> torch.Tensor:
        """``[L, F, G]`` bool: goal g -> leader L's best message -> follower F's best goal returns g (every ordered
        pair of matrix owners, the diagonal included)."""
        best_message = self.matrices.argmax(-1)  # [N, G]
        best_goal = self.matrices.argmax(-2)  # [N, M]
        goals = torch.arange(self.goal_space.n_goals, device=self.matrices.device)
        return best_goal[:, best_message].permute(1, 0, 2) == goals  # [F, L, G] -> [L, F, G]

    def agreement(self) -> torch.Tensor:
        """``[G]``: per goal, the share of (leader, follower) role assignments (ordered pairs of distinct agents,
        or of a population's members) for which goal -> leader's best message -> follower's best goal returns the
        goal (two agents: 1, 0.5 or 0)."""
        n = self.n_members
        off_diagonal = ~torch.eye(n, dtype=torch.bool, device=self.matrices.device)
        return self.decoded()[off_diagonal].float().mean(0)

    def lexicon(self) -> dict[str, float]:
        """How shared the members' lexicon is: ``shared_message``, the share of goals for which every member's
        best message is the same; ``shared_lexicon``, the share for which, in addition, every member decodes that
        message back to the goal (one convention understood by everyone); ``shared_lexicon_cooperative``, the same
        over the cooperative goals only (an individual goal read as another individual goal costs nothing)."""
        best_message = self.matrices.argmax(-1)  # [N, G]
        same = (best_message == best_message[:1]).all(0)  # [G]
        understood = self.decoded().diagonal(dim1=0, dim2=1).all(-1)  # [G]: every member decodes its own message
        shared = same & understood
        coop = self.goal_space.to(shared.device).is_cooperative
        return {"shared_message": float(same.float().mean()), "shared_lexicon": float(shared.float().mean()),
                "shared_lexicon_cooperative": float(shared[coop].float().mean()) if coop.any() else float("nan")}

    def message_entropy(self) -> torch.Tensor:
        """``[N, G]``: entropy (nats) of each agent's message distribution softmax(C_n[g, :] / T) per goal."""
        logp = torch.log_softmax(self.matrices / self.temperature, -1)
        return -(logp.exp() * logp).sum(-1)

    def measures(self) -> dict[str, float]:
        out = {
            "gcg/agreement": float(self.agreement().mean()),
            "gcg/message_entropy": float(self.message_entropy().mean()),
        }
        if self.population:
            out.update({f"gcg/{k}": v for k, v in self.lexicon().items()})
        return out

    # ---------------------------------------------------------------------------------- run records
    def snapshot(self) -> torch.Tensor:
        """The matrices ``[N, G, M]``, kept at every evaluation for the figures."""
        return self.matrices.clone()

    def figures(self, snapshots: list[torch.Tensor], run_dir, title: str) -> list:
        from ..analysis.plots import plot_matrices

        return [plot_matrices(self.matrices, self.goal_space.names, run_dir / "gcg_matrices.png", title,
                              owner="member" if self.population else "agent")]


@dataclass
class GcgConfig(StrategyConfig):
    """Config of the Goal-coordination game (``coordinator=gcg``)."""

    strategy: str = "gcg"
    messages: int = setting(30, ge=1)
    temperature: float = setting(1 / 30, gt=0.0)
    alpha: float = setting(0.1, gt=0.0, le=1.0)
    keep_unvisited: bool = False
    schedule: str = setting("split", choices=SCHEDULES)  # reproduces the paper (docs/RESULTS.md)
    groups: int | None = setting(None, ge=1, optional="the learner's minibatches per epoch")
    epochs: int | None = setting(None, ge=1, optional="the learner's epochs")
    initial_value: float = 0.0  # beyond the paper: optimistic initial values (with keep_unvisited) keep exploring

    def build(self, goal_space, n_agents, learner=None, n_members=None) -> GoalCoordinationGame:
        groups, epochs = self.groups, self.epochs
        if learner is not None:  # the split follows the learner's minibatches unless set
            groups = groups or max(learner.frames_per_batch // learner.minibatch_size, 1)
            epochs = epochs or learner.epochs
        return GoalCoordinationGame(goal_space, n_agents, self.messages, self.temperature, self.alpha,
                                    self.keep_unvisited, self.schedule, groups or 4, epochs or 4, n_members=n_members,
                                    initial_value=self.initial_value)


def _device(generator: torch.Generator | None, like: torch.Tensor) -> torch.device:
    """Where a draw happens: on the generator's device, else on the data's."""
    return like.device if generator is None else generator.device
