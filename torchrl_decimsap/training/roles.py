"""Roles in the cooperative goals of a trained population, or of a trained pair: which member takes
which landmark.

A cooperative goal of two landmarks is reached when the two agents stand on them, one on each (SPEC 2). Which
agent takes which landmark is a convention, as arbitrary as the lexicon's messages, and with a population it has
to be shared too: two members that both learned to take the same landmark of a goal cannot reach it together,
however well the game aligns their goals. This module measures it on a trained run's policies.

For every cooperative goal and ordered pair of distinct members (two slots), ``episodes`` fresh episodes with the
goal handed to both agents (as the coordinated evaluation, SPEC 6, does): each agent's *landmark* is the goal
landmark it stood on for the most steps of the episode (:func:`main_landmarks`; -1 when it touched none).
Per goal (:func:`role_tables`):

- ``success [P, P]`` (row: the slot-0 member, column: the slot-1 member): the share of the pair's episodes in which
  the goal was reached;
- ``same_landmark [P, P]``: the share in which both agents took the same goal landmark;
- ``length [P, P]``: the pair's mean episode length in env steps (an episode that never reaches the goal counts
  the step limit, as the coordinated evaluation's episodes do), and ``length_success [P, P]`` over the episodes
  that reach it only (NaN for a pair that never does): how long a pair takes when it succeeds;
- ``preference [P, 2]``: per member, over all its episodes in either slot, the share whose landmark was the
  goal's first / second landmark (the rest touched neither).

Runs in its own env, seeded from the run's evaluation stream, inside a fork of torch's generator (training's
streams do not move). For a trained run's checkpoint (writes ``roles.json`` in the run directory)::

    python -m torchrl_decimsap.training.roles <run_dir> [--episodes 30]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from torchrl.envs import ExplorationType, TransformedEnv, set_exploration_type
from torchrl.envs.utils import step_mdp

from .. import keys
from ..config import TrainConfig
from ..envs import LandmarksEnv
from ..population import ordered_groups
from ..seeding import stream_seed
from ..transforms import FixedMembers, GoalConditioning
from .components import Components

ROLES = "roles.json"


def main_landmarks(steps_on: torch.Tensor, goal_hot: torch.Tensor) -> torch.Tensor:
    """``[B, N]``: per agent the goal landmark it stood on for the most steps (on a tie the lower landmark index,
    which leans the tables toward a goal's first landmark; ties are rare over an episode's steps), -1 when it stood
    on none (``steps_on [B, N, L]``: steps on each landmark; ``goal_hot [B, N, L]``: the goal's)."""
    on_goal = torch.where(goal_hot.bool(), steps_on.float(), torch.zeros_like(steps_on, dtype=torch.float))
    return torch.where(on_goal.amax(-1) > 0, on_goal.argmax(-1), torch.full(on_goal.shape[:-1], -1))


def role_tables(members: torch.Tensor, landmark: torch.Tensor, success: torch.Tensor, landmarks: list[int],
                n_members: int, length: torch.Tensor | None = None) -> dict:
    """The tables of one goal from its episodes (``members [B, 2]``, ``landmark [B, 2]`` of :func:`main_landmarks`,
    ``success [B]``, ``length [B]`` env steps; ``landmarks``: the goal's two landmarks): ``success``,
    ``same_landmark`` and (given ``length``) ``length`` and ``length_success`` ``[P, P]`` (NaN where a pair has
    no episode, the diagonal),
    ``preference [P, 2]`` (NaN for a member without episodes)."""
    P = n_members
    cell = members[:, 0] * P + members[:, 1]
    count = torch.zeros(P * P).index_add_(0, cell, torch.ones(len(cell)))
    per_pair = lambda x: (torch.zeros(P * P).index_add_(0, cell, x.float()) / count).view(P, P)  # noqa: E731
    same = (landmark[:, 0] == landmark[:, 1]) & (landmark[:, 0] >= 0)
    who, where = members.reshape(-1), landmark.reshape(-1)
    played = torch.zeros(P).index_add_(0, who, torch.ones(len(who)))
    preference = torch.stack([torch.zeros(P).index_add_(0, who, (where == lm).float()) / played
                              for lm in landmarks], -1)
    out = {"landmarks": list(landmarks), "success": per_pair(success).tolist(),
           "same_landmark": per_pair(same).tolist(), "preference": preference.tolist()}
    if length is not None:
        won = torch.zeros(P * P).index_add_(0, cell, success.float())
        out["length"] = per_pair(length).tolist()
        out["length_success"] = (torch.zeros(P * P).index_add_(0, cell, length * success) / won).view(P, P).tolist()
    return out


def roles(cfg: TrainConfig, c: Components, episodes: int | None = None) -> dict:
    """``{"members", "episodes_per_pair", "goals": {goal name: role_tables}}`` for every cooperative goal of two
    landmarks. Two slots only. Without a population (``population=None``) the two agents are members 0 and 1
    and play in their own slots only: the pair (0, 1) is measured, (1, 0) is NaN."""
    P, e = cfg.population, cfg.env
    if e.n_agents != 2:
        raise ValueError(f"roles need 2 agents; got env.n_agents={e.n_agents}")
    episodes = episodes or cfg.eval_episodes
    gs = c.goal_space
    pairs = torch.tensor([[0, 1]]) if P is None else ordered_groups(P, 2, cap=P * (P - 1))
    population, P = P is not None, P or 2
    members = pairs.repeat_interleave(episodes, 0)  # [W, 2]
    seed = stream_seed(cfg.seed, "evaluation")
    mode = ExplorationType.DETERMINISTIC if cfg.eval_deterministic else ExplorationType.RANDOM
    out = {"members": P, "episodes_per_pair": episodes, "goals": {}}
    devices = [torch.device(cfg.device)] if torch.device(cfg.device).type == "cuda" else []
    with torch.random.fork_rng(devices=devices), set_exploration_type(mode), torch.no_grad():
        torch.manual_seed(seed)
        for g in range(gs.n_goals):
            hot = gs.multi_hot(torch.tensor([g]))[0].bool()
            if int(hot.sum()) != 2:
                continue  # individual goals have no roles to share
            goals = torch.full((len(members), 2), g, dtype=torch.long)
            base = LandmarksEnv(e.layout, num_envs=len(members), n_agents=2, max_steps=e.max_steps,
                                device=cfg.device, seed=seed + g)
            env = TransformedEnv(base, GoalConditioning(gs, goals=goals.clone(),
                                                        observe_other_goals=c.coordinator.observe_other_goals))
            if population:
                env.append_transform(FixedMembers(members, P))
            goal_hot = gs.multi_hot(goals).bool()
            landmark, success, length = _play(env, c.actor, base.max_steps, goal_hot)
            out["goals"][gs.names[g]] = role_tables(members, landmark, success, hot.nonzero().flatten().tolist(), P,
                                                    length)
    return out


def _play(env, policy, max_steps: int, goal_hot: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One fresh episode per world: :func:`main_landmarks` over the episode's steps, success and the episode's
    length in env steps (``max_steps`` for a world that never ends)."""
    B = env.batch_size[0]
    finished, success = torch.zeros(B, dtype=torch.bool), torch.zeros(B, dtype=torch.bool)
    length = torch.full((B,), float(max_steps))
    steps_on = torch.zeros(goal_hot.shape)
    td = env.reset()
    for t in range(max_steps):
        td = env.step(policy(td))
        nxt = td.get("next")
        steps_on += nxt.get(keys.TOUCHES).cpu().float() * (~finished)[:, None, None]
        done = nxt.get(keys.DONE).squeeze(-1).cpu() & ~finished
        success |= done & nxt.get(keys.AGENT_TERMINATED).squeeze(-1).cpu().all(-1)
        length[done] = t + 1
        finished |= done
        if finished.all():
            break
        td = step_mdp(td)
    return main_landmarks(steps_on, goal_hot), success, length


def write_roles(run_dir: Path, cfg: TrainConfig, c: Components, episodes: int | None = None) -> dict:
    """``roles.json`` in ``run_dir`` (written whole, then renamed); returns the tables."""
    table = roles(cfg, c, episodes)
    tmp = run_dir / f"{ROLES}.tmp"
    tmp.write_text(json.dumps(table))
    tmp.replace(run_dir / ROLES)
    return table


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m torchrl_decimsap.training.roles", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--episodes", type=int, default=None, help="per goal and pair (default: eval_episodes)")
    args = parser.parse_args(argv)
    if args.episodes is not None and args.episodes < 1:
        parser.error(f"--episodes {args.episodes} is not allowed; allowed: an integer >= 1")
    from ..analysis.roles_report import failing_pairs, fixed_role_cells
    from ..config_files import load_config
    from .components import load_run

    cfg = load_config(args.run_dir / "config.yaml")
    if cfg.env.n_agents != 2:
        parser.error(f"{args.run_dir} has env.n_agents={cfg.env.n_agents}; roles are measured for 2 agents only")
    table = write_roles(args.run_dir, cfg, load_run(args.run_dir), args.episodes)
    for name, t in table["goals"].items():
        pref = ", ".join(f"{m}: {p[0]:.2f}/{p[1]:.2f}" for m, p in enumerate(t["preference"]))
        print(f"goal {name} (landmarks {t['landmarks']}), per member the share on each landmark: {pref}")
    for name, a, b, s, same in failing_pairs(table):
        print(f"  goal {name}, members {a} (slot 0) and {b} (slot 1): success {s:.2f}, same landmark {same:.2f}")
    fixed = sorted(fixed_role_cells(table))
    print("pairs holding the same fixed role: " + (", ".join(f"{g}: {a}-{b}" for g, a, b in fixed) or "none"))
    print(f"roles: {args.run_dir / ROLES}")


if __name__ == "__main__":
    main()
