"""Cross-play of a trained population: do the members' policies fit together, and does each pair's own
game pick goals they can reach?

For every ordered pair of distinct members (two slots):

- **coordinated** ``[P, P]`` (row: the member in slot 0, column: the member in slot 1): the coordinated
  evaluation of SPEC 6 (every goal handed to both, ``episodes`` fresh episodes per goal), normalised reward;
- **game** ``[P, P]`` (row: the leader, column: the follower; for strategies without a leader, the members of
  slot 0 and slot 1): the same number of episodes with the goals the run's strategy hands out to that pair (for
  gcg: the leader's goal from its sampler, its message from its matrix, the follower's goal decoded with its own
  matrix), normalised by the best reward of the goals handed out (SPEC 7's normalised reward).

Both run in their own env, seeded from the run's evaluation stream, inside a fork of torch's generator: nothing of
the training's random streams moves. A run with a population writes ``cross_play.json`` and ``cross_play.png``
when it finishes; for a trained run's checkpoint::

    python -m torchrl_decimsap.training.cross_play <run_dir> [--episodes 10]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from torchrl.envs import ExplorationType, TransformedEnv, set_exploration_type

from ..config import TrainConfig
from ..envs import LandmarksEnv
from ..population import group_name, ordered_groups
from ..seeding import stream_seed
from ..transforms import FixedMembers, GoalConditioning
from .components import Components
from .evaluation import CoordinatedEvaluator, play_episodes


def cross_play(cfg: TrainConfig, c: Components, episodes: int | None = None) -> dict:
    """``{"members", "coordinated", "game", "game_rows"}``: the two ``[P, P]`` tables (lists; NaN on the diagonal)
    and what the game table's rows and columns are. Two slots only."""
    P, e = cfg.population, cfg.env
    if P is None or e.n_agents != 2:
        raise ValueError(f"cross-play needs a population and 2 agents; got population={P}, env.n_agents={e.n_agents}")
    episodes = episodes or cfg.eval_episodes
    pairs = ordered_groups(P, 2, cap=P * (P - 1))
    seed = stream_seed(cfg.seed, "evaluation")
    mode = ExplorationType.DETERMINISTIC if cfg.eval_deterministic else ExplorationType.RANDOM
    with torch.random.fork_rng(devices=[]):
        coordinated_eval = CoordinatedEvaluator(e.layout, 2, c.goal_space, episodes, e.max_steps,
                                                c.coordinator.observe_other_goals, seed=seed, device=cfg.device,
                                                groups=pairs, n_members=P)
        measures = coordinated_eval.run(c.actor, cfg.eval_deterministic)
        coordinated = torch.full((P, P), float("nan"))
        for a, b in pairs.tolist():
            coordinated[a, b] = measures[f"eval/group/{group_name((a, b))}/reward_normalized"]
        torch.manual_seed(seed)
        with set_exploration_type(mode), torch.no_grad():
            game, rows = _game_table(cfg, c, pairs, episodes * c.goal_space.n_goals, seed)
    return {"members": P, "episodes_per_pair": episodes * c.goal_space.n_goals, "coordinated": coordinated.tolist(),
            "game": game.tolist(), "game_rows": rows}


def _game_table(cfg: TrainConfig, c: Components, pairs: torch.Tensor, per_pair: int, seed: int):
    """The pairs' episodes with the goals their strategy hands out; reward normalised per (leader, follower)."""
    P, e = cfg.population, cfg.env
    members = pairs.repeat_interleave(per_pair, 0)  # [W, 2]
    generator = torch.Generator().manual_seed(seed)
    assignment = c.coordinator.strategy.assign(len(members), c.coordinator.sampler, generator, members)
    goals = assignment.goal_index
    has_leader = bool(assignment.is_leader.any())
    if has_leader:  # rows: the leader, columns: the follower
        lead = assignment.is_leader.float().argmax(-1)
        first, second = members.gather(1, lead[:, None]).squeeze(-1), members.gather(1, 1 - lead[:, None]).squeeze(-1)
    else:
        first, second = members[:, 0], members[:, 1]
    base = LandmarksEnv(e.layout, num_envs=len(members), n_agents=2, max_steps=e.max_steps, device=cfg.device,
                        seed=seed)
    env = TransformedEnv(base, GoalConditioning(c.goal_space, goals=goals.clone(),
                                                observe_other_goals=c.coordinator.observe_other_goals))
    env.append_transform(FixedMembers(members, P))
    goal_hot = c.goal_space.multi_hot(goals).bool()
    group_reward, *_ = play_episodes(env, c.actor, base.max_steps, goal_hot)
    best = c.goal_space.reward(goals).sum(-1)
    cell = first * P + second
    reward = torch.zeros(P * P).index_add_(0, cell, group_reward)
    possible = torch.zeros(P * P).index_add_(0, cell, best.float())
    table = (reward / possible).view(P, P)  # 0/0 (a pair never in these roles): NaN
    return table, "leader" if has_leader else "slot 0 member"


def write_cross_play(run_dir: Path, cfg: TrainConfig, c: Components, title: str = "") -> dict:
    """``cross_play.json`` and ``cross_play.png`` in ``run_dir``; returns the tables."""
    from ..analysis.plots import plot_cross_play

    table = cross_play(cfg, c)
    tmp = run_dir / "cross_play.json.tmp"
    tmp.write_text(json.dumps(table))
    tmp.replace(run_dir / "cross_play.json")
    plot_cross_play(table, run_dir / "cross_play.png", title)
    return table


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m torchrl_decimsap.training.cross_play", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--episodes", type=int, default=None, help="per goal and pair (default: eval_episodes)")
    args = parser.parse_args(argv)
    from .components import load_run

    c = load_run(args.run_dir)
    from ..config_files import load_config

    cfg = load_config(args.run_dir / "config.yaml")
    table = cross_play(cfg, c, args.episodes)
    from ..analysis.plots import plot_cross_play

    print(plot_cross_play(table, args.run_dir / "cross_play.png", str(args.run_dir)))
    print(json.dumps(table))


if __name__ == "__main__":
    main()
