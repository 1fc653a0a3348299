"""The coordination game alone, with the environment replaced by a stand-in reward (SPEC.md section 4).

A test of the game's mechanics, not of training: in training, alignment co-evolves with the policies. Each
"update" hands out goals for ``episodes`` episodes, pays every agent the stand-in reward and lets the strategy
learn from those episodes:

- ``cooperative``: cooperative goals only; every agent gets 1 when all agents hold the same goal, else 0;
- ``all``: all goals; an individual goal pays a sure 1/beta, a cooperative goal 1 when all agents share it;
- ``all`` with ``--reward solved``: SPEC 3's touch rule for policies that solve every goal with fixed roles
  (:func:`solved_reward`), under which a misread message can pay more than an aligned one (the risky follower).

    python -m torchrl_decimsap.coordination.standin            # the tables in docs/COORDINATION.md
    python -m torchrl_decimsap.coordination.standin --schedules --betas 2 --messages 30   # schedules compared
    python -m torchrl_decimsap.coordination.standin --populations 2 4 8 16   # time to a shared lexicon vs P
    python -m torchrl_decimsap.coordination.standin --exploring --seeds 10 --updates 40 --betas 2 4  # optimism
    python -m torchrl_decimsap.coordination.standin --branch-temperature 0.1 --updates 200 --episodes 203 --betas 2
    python -m torchrl_decimsap.coordination.standin --betas 2 8 --messages 30 --updates 200 --episodes 203
        --temperatures 0.0333 0.0167 0.00833           # (one line) beta against the game's temperature
    python -m torchrl_decimsap.coordination.standin --landmarks 3 --betas 1 2 4 8 --messages 30 --updates 200
        --episodes 200 --seeds 10 --reward solved      # (one line) the risky follower's payoffs, the game alone

With a population (:func:`play_population`) every episode's agents are drawn from ``P`` members
(:class:`~torchrl_decimsap.population.MemberDraw`), each with its own matrix, and the record also says how far
the lexicon is shared (:meth:`~.game.GoalCoordinationGame.lexicon`).
"""

from __future__ import annotations

import argparse
import functools
import json

import torch
from tensordict import TensorDict

from ..goals import GoalSpace
from ..measures import alignment
from ..population import MemberDraw
from ..samplers import UniformSampler
from . import make_strategy


def standin_reward(goal_index: torch.Tensor, goal_space: GoalSpace) -> torch.Tensor:
    """``[E, N]``: 1/beta for an individual goal, 1 for a cooperative goal held by every agent, else 0."""
    shared = (goal_index == goal_index[:, :1]).all(-1, keepdim=True)
    coop = goal_space.is_cooperative[goal_index]
    return torch.where(coop, shared.float(), goal_space.reward(goal_index))


def solved_reward(goal_index: torch.Tensor, goal_space: GoalSpace, roles: torch.Tensor | None = None) -> torch.Tensor:
    """``[E, N]``: SPEC 3's reward for policies that have learned every goal with fixed roles (a model, not the env).

    Each agent touches one landmark of its goal: its only one for an individual goal; for a cooperative goal the
    ``(i + roles[goal]) % size``-th (0 by default), i.e. complementary fixed roles when both hold the goal (the
    trained pairs' specialization is 1.0, RESULTS.md). A finished agent keeps touching (SPEC 2), so SPEC 3's
    achievement rule (:meth:`GoalSpace.achieved_by`) decides who is paid: a follower that reads a leader's
    individual "100" as "110" and holds the role of landmark 1 is paid 1 where reading it right pays 0.5 (the
    paper's "risky follower").
    """
    held = goal_space.goals[goal_index]  # [E, N, L]
    size = held.sum(-1).long()  # [E, N]
    agent = torch.arange(goal_index.shape[-1])
    offset = roles[goal_index] if roles is not None else torch.zeros_like(goal_index)
    rank = (agent + offset) % size  # which of the goal's landmarks each agent takes
    touches = held * (held.cumsum(-1) == (rank + 1).unsqueeze(-1))
    return goal_space.achieved_by(goal_index, touches > 0).float() * goal_space.reward(goal_index)


REWARDS = {"standin": standin_reward, "solved": solved_reward}


def play(goal_space: GoalSpace, n_agents: int = 2, updates: int = 20, episodes: int = 500, seed: int = 0,
         strategy: str = "gcg", reward: str = "standin", coop_ramp: int = 0, **strategy_kwargs) -> list[float]:
    """Alignment of the episodes of each update (:func:`play_game` without the game)."""
    return play_game(goal_space, n_agents, updates, episodes, seed, strategy, reward, coop_ramp, **strategy_kwargs)[0]


def play_game(goal_space: GoalSpace, n_agents: int = 2, updates: int = 20, episodes: int = 500, seed: int = 0,
              strategy: str = "gcg", reward: str = "standin", coop_ramp: int = 0, **strategy_kwargs):
    """``(alignment of each update, the strategy at the end)``. ``reward``: a key of :data:`REWARDS`;
    ``coop_ramp`` > 0 pays a cooperative goal's reward only with probability min(1, (update + 1) / coop_ramp), a
    crude stand-in for policies that learn the cooperative goals later than the individual ones."""
    if reward not in REWARDS:
        raise ValueError(f"reward {reward!r} is not allowed; allowed: {sorted(REWARDS)}")
    gen = torch.Generator().manual_seed(seed)
    game = make_strategy(strategy, goal_space, n_agents, **strategy_kwargs)
    sampler = UniformSampler(n_agents, goal_space.n_goals)
    pay = REWARDS[reward]
    if pay is solved_reward:  # each cooperative goal's roles drawn once per seed, as training's pairs learn their own
        pay = functools.partial(solved_reward, roles=torch.randint(0, n_agents, (goal_space.n_goals,), generator=gen))
    return [_update(game, goal_space, sampler, gen, episodes, pay,
                    min(1.0, (u + 1) / coop_ramp) if coop_ramp > 0 else 1.0) for u in range(updates)], game


def play_population(goal_space: GoalSpace, population: int, n_agents: int = 2, updates: int = 20,
                    episodes: int = 500, seed: int = 0, **game_kwargs) -> list[dict[str, float]]:
    """The game in a population of ``population`` members; per update: the alignment of its episodes, the game's
    agreement over every ordered pair of members and the lexicon's sharedness (``shared_message``,
    ``shared_lexicon``)."""
    gen = torch.Generator().manual_seed(seed)
    game = make_strategy("gcg", goal_space, n_agents, n_members=population, **game_kwargs)
    sampler, draw = UniformSampler(population, goal_space.n_goals), MemberDraw(population, n_agents)
    out = []
    for _ in range(updates):
        members = draw(episodes, gen)
        a = game.assign(episodes, sampler, gen, members)
        reward = standin_reward(a.goal_index, goal_space)
        game.update(TensorDict({"goal_index": a.goal_index, "message": a.message, "is_leader": a.is_leader,
                                "episode_reward": reward, "member": members}, batch_size=a.goal_index.shape), gen)
        out.append({"alignment": alignment(a.goal_index, goal_space), "agreement": float(game.agreement().mean()),
                    **game.lexicon()})
    return out


def branch(goal_space: GoalSpace, temperature: float, updates: int = 200, after: int = 25, episodes: int = 500,
           seed: int = 0) -> dict[str, float]:
    """The game converged at the paper's temperature for ``updates`` updates, then continued ``after`` updates
    from the same matrices at the paper's temperature (control) and at ``temperature``: the mean alignment of the
    last 5 updates of each (as the branches of trained checkpoints in docs/RESULTS.md)."""
    gen = torch.Generator().manual_seed(seed)
    game, sampler = make_strategy("gcg", goal_space, 2), UniformSampler(2, goal_space.n_goals)
    for _ in range(updates):
        _update(game, goal_space, sampler, gen, episodes)
    out = {}
    for name, t in (("control", game.temperature), ("branch", temperature)):
        copy = make_strategy("gcg", goal_space, 2, temperature=t)
        copy.matrices.copy_(game.matrices)
        branch_gen = torch.Generator().manual_seed(seed + 100)
        tail = [_update(copy, goal_space, sampler, branch_gen, episodes) for _ in range(after)][-5:]
        out[name] = sum(tail) / len(tail)
    return out


def _update(game, goal_space: GoalSpace, sampler, gen: torch.Generator, episodes: int, pay=standin_reward,
            coop_success: float = 1.0) -> float:
    """One update of ``episodes`` stand-in episodes, paid by ``pay(goal_index, goal_space) -> [E, N]``; their
    alignment."""
    a = game.assign(episodes, sampler, gen)
    paid = pay(a.goal_index, goal_space)
    if coop_success < 1.0:
        missed = goal_space.is_cooperative[a.goal_index] & (torch.rand(paid.shape, generator=gen) >= coop_success)
        paid = paid.masked_fill(missed, 0.0)
    game.update(TensorDict({"goal_index": a.goal_index, "message": a.message, "is_leader": a.is_leader,
                            "episode_reward": paid}, batch_size=a.goal_index.shape), gen)
    return alignment(a.goal_index, goal_space)


SCHEDULE_STUDY = {  # the game's update schedules, and controls that change one thing each
    "batch: 1 update": {"schedule": "batch"},
    "split 4 groups x 4 epochs (default)": {"schedule": "split", "groups": 4, "epochs": 4},
    "split 16 groups x 1 epoch": {"schedule": "split", "groups": 16, "epochs": 1},
    "split 4 groups x 1 epoch": {"schedule": "split", "groups": 4, "epochs": 1},
    "16 full-batch updates (1 group x 16 epochs)": {"schedule": "split", "groups": 1, "epochs": 16},
    "batch, alpha 0.815 (= 1 - 0.9^16)": {"schedule": "batch", "alpha": 1 - 0.9**16},
    "split 4 x 4, keep unvisited": {"schedule": "split", "groups": 4, "epochs": 4, "keep_unvisited": True},
    "batch, keep unvisited": {"schedule": "batch", "keep_unvisited": True},
}

EXPLORING_STUDY = {  # beyond the paper: optimistic initial values, against the paper's rule
    "paper: 0, decay": {},
    "0, keep unvisited": {"keep_unvisited": True},
    "optimistic 1, decay": {"initial_value": 1.0},
    "optimistic 1, keep unvisited": {"initial_value": 1.0, "keep_unvisited": True},
    "optimistic 2, keep unvisited": {"initial_value": 2.0, "keep_unvisited": True},
}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m torchrl_decimsap.coordination.standin", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--landmarks", type=int, default=6)
    parser.add_argument("--updates", type=int, default=50)
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--betas", type=float, nargs="+", default=[2.0, 4.0, 8.0])
    parser.add_argument("--messages", type=int, nargs="+", default=[21, 30, 40])
    parser.add_argument("--keep-unvisited", action="store_true")
    parser.add_argument("--temperatures", type=float, nargs="+", default=[1 / 30], metavar="T",
                        help="game temperatures of the all-goals table (default: the paper's 1/30)")
    parser.add_argument("--reward", choices=sorted(REWARDS), default="standin",
                        help="the all-goals table's reward: 'standin' (a cooperative goal pays only when shared) or "
                             "'solved' (SPEC 3's rule for policies that solve every goal: the risky follower pays)")
    parser.add_argument("--coop-ramp", type=int, default=0, metavar="U",
                        help="the all-goals table: a cooperative goal pays with probability min(1, update / U) "
                             "(policies that learn cooperative goals late); 0: from the start")
    parser.add_argument("--schedules", action="store_true", help="compare the update schedules (SCHEDULE_STUDY)")
    parser.add_argument("--branch-temperature", type=float, default=None, metavar="T",
                        help="converge at the paper's T for --updates updates, then continue 25 updates at T "
                             "(and at the paper's T, the control), all goals, each beta of --betas")
    parser.add_argument("--exploring", action="store_true",
                        help="optimistic initial values against the paper's rule (EXPLORING_STUDY; beyond the paper)")
    parser.add_argument("--populations", type=int, nargs="+", default=None,
                        help="population sizes: updates until the lexicon is shared, cooperative goals only")
    args = parser.parse_args(argv)
    if not all(t > 0 for t in args.temperatures):
        parser.error(f"--temperatures {args.temperatures} is not allowed; allowed: numbers > 0")
    if args.coop_ramp < 0:
        parser.error(f"--coop-ramp {args.coop_ramp} is not allowed; allowed: 0 (off) or a number of updates > 0")
    import warnings

    from ..analysis.misreadings import kind_counts, misreadings  # the analysis reads the game, not the reverse

    warnings.simplefilter("ignore")
    if args.populations:
        coop = GoalSpace(args.landmarks, goal_set="cooperative")
        for p in args.populations:
            runs = [play_population(coop, p, updates=args.updates, episodes=args.episodes, seed=s,
                                    messages=args.messages[0]) for s in range(args.seeds)]
            print(json.dumps({"population": p, "messages": args.messages[0], "episodes_per_update": args.episodes,
                              "updates_to_shared_lexicon": [next((i + 1 for i, r in enumerate(run)
                                                                  if r["shared_lexicon"] == 1.0), None) for run in runs],
                              "final_alignment": [round(run[-1]["alignment"], 3) for run in runs],
                              "final_shared_lexicon": [round(run[-1]["shared_lexicon"], 3) for run in runs]}),
                  flush=True)
        return
    if args.branch_temperature is not None:
        for beta in args.betas:
            runs = [branch(GoalSpace(args.landmarks, beta=beta), args.branch_temperature, args.updates,
                           episodes=args.episodes, seed=s) for s in range(args.seeds)]
            print(json.dumps({"landmarks": args.landmarks, "beta": beta, "episodes_per_update": args.episodes,
                              "converged_updates": args.updates, "temperature": args.branch_temperature,
                              "control": [round(r["control"], 2) for r in runs],
                              "branch": [round(r["branch"], 2) for r in runs]}), flush=True)
        return
    if args.schedules or args.exploring:
        for beta in args.betas:
            space = GoalSpace(args.landmarks, beta=beta)
            for name, kwargs in (EXPLORING_STUDY if args.exploring else SCHEDULE_STUDY).items():
                runs = [play(space, updates=args.updates, episodes=args.episodes, seed=s, messages=args.messages[0],
                             **kwargs) for s in range(args.seeds)]
                finals = [r[-1] for r in runs]
                print(json.dumps({"beta": beta, "messages": args.messages[0], "schedule": name,
                                  "final_alignment": [round(a, 3) for a in finals],
                                  "mean": round(sum(finals) / len(finals), 3)}), flush=True)
        return
    coop = GoalSpace(args.landmarks, goal_set="cooperative")
    for m in args.messages:
        runs = [play(coop, updates=args.updates, episodes=args.episodes, seed=s, messages=m,
                     keep_unvisited=args.keep_unvisited) for s in range(args.seeds)]
        print(json.dumps({"goal_set": "cooperative", "messages": m, "final_alignment": [round(r[-1], 3) for r in runs],
                          "updates_to_0.95": [next((i + 1 for i, a in enumerate(r) if a >= 0.95), None) for r in runs]}))
    for beta in args.betas:
        space = GoalSpace(args.landmarks, beta=beta)
        for m in args.messages:
            for t in args.temperatures:
                played = [play_game(space, updates=args.updates, episodes=args.episodes, seed=s, messages=m,
                                    keep_unvisited=args.keep_unvisited, temperature=t, reward=args.reward,
                                    coop_ramp=args.coop_ramp) for s in range(args.seeds)]
                runs = [r for r, _ in played]
                last = [sum(r[-20:]) / len(r[-20:]) for r in runs]
                kinds = {}  # the end matrices' misread (goal, leader) cells by kind, summed over the seeds
                for _, game in played:
                    for kind, n in kind_counts(misreadings(game.matrices, space)).items():
                        kinds[kind] = kinds.get(kind, 0) + n
                print(json.dumps({"goal_set": "all", "beta": beta, "messages": m, "temperature": round(t, 6),
                                  "reward": args.reward, "coop_ramp": args.coop_ramp, "misread_cells": kinds,
                                  "final_alignment": [round(r[-1], 3) for r in runs],
                                  "mean": round(sum(r[-1] for r in runs) / len(runs), 3),
                                  "last_20_updates": [round(a, 3) for a in last]}))


if __name__ == "__main__":
    main()
