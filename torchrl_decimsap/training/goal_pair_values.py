"""Do the critics detect infeasible episodes? A trained run's values per pair of goals (paper appendices
"Both goals observable" and "Analysis of CTDE"; SPEC 4, both-goals, and SPEC 5, CTDE).

The paper's account of why independent agents learn slowly: they cannot see the other's goal, so an episode
whose pair of goals cannot be achieved together looks, to an agent's critic, like one it played badly. Both-goals
(every agent observes the other's goal) and CTDE (each critic sees every observation, so both goals) could learn
to give such pairs a low value; the paper's appendix shows that both do, and that this does not make both-goals
better than independent.

For every ordered pair (own goal, partner's goal) of a 2-agent run, the same ``starts`` start states (drawn once,
from ``seed``) are played with agent 0 on one goal and agent 1 on the other:

- ``value [N, G, G]`` (agent, own goal, partner's goal): the agent's critic at the first step, mean over the
  starts (CTDE critics read the partner's first action too: the policy's draw);
- ``reward [N, G, G]``: the agent's own reward in the episode that follows (0, 1/beta or 1), mean over the starts:
  what the pair actually achieves, so that "infeasible" is measured, not assumed;
- ``category [G, G]`` of each pair for the agent holding the first goal: ``individual`` (its goal has one
  landmark: someone touching it suffices), else, for a cooperative goal, the paper's classes of the partner's
  goal by shared landmarks: ``same``; ``overlapping`` (shares some, the paper's "partially aligned"); ``disjoint``
  (shares none, the paper's "incompatible": a partner who ends on another landmark stays there), the last two
  split by the partner's goal being cooperative or individual (``overlapping_individual``, ...): on 3 landmarks
  two cooperative goals always share a landmark, so every disjoint pair there has an individual partner.

A critic that ignores the partner's goal (IPPO with independent goals: its observation does not hold it) gives
every partner's goal the same value, so ``partner_spread`` (the mean over own goals of the largest minus the
smallest value over partner's goals) is 0 for it by construction: the control. Run it on a run directory with a
checkpoint::

    python -m torchrl_decimsap.training.goal_pair_values <run_dir> [--starts 16] [--out values.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from torchrl.envs import ExplorationType, TransformedEnv, set_exploration_type

from .. import keys
from ..env_factory import is_factory
from ..envs import LandmarksEnv
from ..goals import GoalSpace
from ..learners import critic_input_module
from ..learners.models import STATE_VALUE
from ..seeding import stream_seed
from ..transforms import GoalConditioning
from .evaluation import play_episodes

CATEGORIES = ("individual", "same", "overlapping_cooperative", "overlapping_individual", "disjoint_cooperative",
              "disjoint_individual")


def pair_categories(goal_space: GoalSpace) -> list[list[str]]:
    """``[G][G]``: the category of (own goal, partner's goal) for the agent holding the own goal."""
    hot = goal_space.goals.bool()
    out = []
    for g in range(goal_space.n_goals):
        row = []
        for h in range(goal_space.n_goals):
            if not goal_space.is_cooperative[g]:
                row.append("individual")
            elif g == h:
                row.append("same")
            else:
                shared = "overlapping" if (hot[g] & hot[h]).any() else "disjoint"
                row.append(f"{shared}_{'cooperative' if goal_space.is_cooperative[h] else 'individual'}")
        out.append(row)
    return out


@torch.no_grad()
def goal_pair_values(run_dir: str | Path, starts: int = 16, seed: int | None = None) -> dict:
    """The tables of the module's docstring for the run in ``run_dir`` (its last checkpoint), as lists."""
    from ..config_files import load_config
    from .components import load_run

    run_dir = Path(run_dir)
    cfg = load_config(run_dir / "config.yaml")
    e = cfg.env
    if is_factory(e):
        raise ValueError(f"goal-pair values place agents in Cooperative Landmarks; {run_dir} trained on a factory env "
                         f"(env._target_={e._target_!r})")
    if e.n_agents != 2 or cfg.population is not None or cfg.model.name != "mlp":
        raise ValueError(f"goal-pair values need 2 agents, no population and MLP networks; {run_dir} has "
                         f"env.n_agents={e.n_agents}, population={cfg.population}, model={cfg.model.name}")
    if isinstance(starts, bool) or not isinstance(starts, int) or starts < 1:
        raise ValueError(f"starts={starts!r} is not allowed; allowed: an integer >= 1")
    c = load_run(run_dir)
    gs, G = c.goal_space, c.goal_space.n_goals
    seed = stream_seed(cfg.seed, "evaluation") if seed is None else seed
    own, partner = torch.meshgrid(torch.arange(G), torch.arange(G), indexing="ij")  # agent 0's, agent 1's goal
    pairs = torch.stack([own.flatten(), partner.flatten()], -1).repeat_interleave(starts, 0)  # [G * G * S, 2]
    base = LandmarksEnv(e.layout, num_envs=len(pairs), n_agents=2, max_steps=e.max_steps, device=cfg.device,
                        seed=seed)
    env = TransformedEnv(base, GoalConditioning(gs, goals=pairs.clone(),
                                                observe_other_goals=c.coordinator.observe_other_goals))
    positions, headings = base.world.sample_spawn(starts, torch.Generator().manual_seed(seed))
    base.set_spawn(positions.repeat(G * G, 1, 1), headings.repeat(G * G, 1))  # the same starts for every pair
    features = critic_input_module(cfg.algorithm.name)
    with torch.random.fork_rng(devices=[]), set_exploration_type(ExplorationType.RANDOM):
        torch.manual_seed(seed)
        td = c.actor(env.reset())
        if features is not None:
            features(td)
        value = c.critic(td).get(STATE_VALUE).squeeze(-1)  # [G * G * S, 2]
        reward = play_episodes(env, c.actor, base.max_steps, gs.multi_hot(pairs).bool(),
                               per_agent=True)[0]
    # agent 0 holds the first goal of each pair, agent 1 the second: index both as (own, partner)
    per_pair = lambda x: x.view(G, G, starts, 2).mean(2)  # noqa: E731  [own of agent 0, own of agent 1, agent]
    v, r = per_pair(value), per_pair(reward)
    value_t = torch.stack([v[..., 0], v[..., 1].T])  # [agent, own goal, partner's goal]
    reward_t = torch.stack([r[..., 0], r[..., 1].T])
    return {"run": str(run_dir), "method": {"coordinator": cfg.coordinator.strategy, "algorithm": cfg.algorithm.name},
            "seed": cfg.seed, "starts": starts, "goals": gs.names, "value": value_t.tolist(),
            "reward": reward_t.tolist(), "category": pair_categories(gs), **summarize(value_t, reward_t, gs)}


def summarize(value: torch.Tensor, reward: torch.Tensor, goal_space: GoalSpace) -> dict:
    """Per category (over agents and pairs): the mean value and the mean reward; and ``partner_spread``."""
    cats = pair_categories(goal_space)
    out = {}
    for cat in CATEGORIES:
        mask = torch.tensor([[c == cat for c in row] for row in cats])
        if mask.any():
            out[cat] = {"pairs": int(mask.sum()), "value": float(value[:, mask].mean()),
                        "reward": float(reward[:, mask].mean())}
    return {"by_category": out, "partner_spread": float((value.amax(-1) - value.amin(-1)).mean())}


def format_table(result: dict) -> str:
    """The per-category summary as markdown rows."""
    lines = ["| pairs (own goal's class of the partner's) | pairs | mean value | mean own reward |", "|---|---|---|---|"]
    for cat, row in result["by_category"].items():
        lines.append(f"| {cat} | {row['pairs']} | {row['value']:.3f} | {row['reward']:.3f} |")
    lines.append(f"\npartner spread of the value: {result['partner_spread']:.3f}")
    return "\n".join(lines)


def format_methods(results: list[dict]) -> str:
    """One markdown row per method (coordinator, algorithm) over its runs: the mean value / mean own reward per
    class of pairs, and the partner spread (means over the runs; the runs' seeds named)."""
    methods: dict[tuple, list[dict]] = {}
    for r in results:
        methods.setdefault((r["method"]["coordinator"], r["method"]["algorithm"]), []).append(r)
    cats = [c for c in CATEGORIES if any(c in r["by_category"] for r in results)]
    lines = ["| method | seeds | partner spread | " + " | ".join(f"{c}: value / reward" for c in cats) + " |",
             "|---|---|---|" + "---|" * len(cats)]
    mean = lambda xs: sum(xs) / len(xs)  # noqa: E731
    for (coordinator, algorithm), runs in methods.items():
        cells = []
        for c in cats:
            rows = [r["by_category"][c] for r in runs if c in r["by_category"]]
            cells.append(f"{mean([x['value'] for x in rows]):.3f} / {mean([x['reward'] for x in rows]):.3f}")
        seeds = ", ".join(str(r["seed"]) for r in runs)
        lines.append(f"| {coordinator}, {algorithm} | {seeds} | {mean([r['partner_spread'] for r in runs]):.3f} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m torchrl_decimsap.training.goal_pair_values", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", type=Path, nargs="+", help="run directories with a checkpoint")
    parser.add_argument("--starts", type=int, default=16, help="start states per pair of goals (default 16)")
    parser.add_argument("--out", type=Path, default=None, help="write every run's tables to this JSON file")
    args = parser.parse_args(argv)
    if args.starts < 1:
        parser.error(f"--starts must be at least 1, got {args.starts}")
    missing = [str(d) for d in args.run_dirs if not (d / "checkpoint.pt").is_file()]
    if missing:
        parser.error(f"no checkpoint.pt in {', '.join(missing)}: nothing trained to read")
    results = []
    for d in args.run_dirs:
        try:
            result = goal_pair_values(d, args.starts)
        except ValueError as err:
            parser.exit(2, f"error: {err}\n")
        results.append(result)
        print(f"{d} ({result['method']['coordinator']}, {result['method']['algorithm']}, seed {result['seed']}):")
        print(format_table(result) + "\n")
    if len(results) > 1:
        print("Per method (means over its runs):\n" + format_methods(results))
    if args.out is not None:
        tmp = args.out.with_name(args.out.name + ".tmp")
        tmp.write_text(json.dumps(results))
        tmp.replace(args.out)


if __name__ == "__main__":
    main()


__all__ = ["CATEGORIES", "format_methods", "goal_pair_values", "pair_categories", "summarize"]
