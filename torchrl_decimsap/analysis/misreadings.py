"""Why the Goal-coordination game stays misaligned: each misread goal in a gcg run's matrices, by what the
misreading pays (the game: SPEC.md section 4, paper section 4.3).

A goal ``g`` is *misread* for a (leader, follower) pair when the leader's best message for ``g`` is decoded by
the follower's best goal for that message as another goal ``g'``
(:meth:`~..coordination.game.GoalCoordinationGame.decoded`).
The agents maximise only their own rewards (SPEC 4), so whether a misreading can last depends on what it pays
each of them against aligning. Read from the goals' landmarks, with goal-conditioned policies that reach their own
goal's landmarks (an individual goal is achieved when any agent touches its landmark; a cooperative goal when
different agents touch each of its landmarks; an individual goal pays ``1/beta``, a cooperative one 1; SPEC 2-3):

- ``neutral``: an individual goal read as another individual goal. Each agent reaches its own landmark and is
  paid ``1/beta``, as when aligned: no reward tells either agent to change it.
- ``risky follower``: an individual goal ``{k}`` read as a cooperative goal holding ``k``. The leader's touch of
  ``k`` completes half the follower's goal: the follower is paid 1 instead of ``1/beta``, the leader the same
  (the paper's risky follower; at beta > 1 the follower's reward pushes *away* from aligning).
- ``timid follower``: a cooperative goal read as one of its own landmarks' individual goals. The follower's touch
  lets the leader complete its goal: the leader is paid 1 as when aligned, the follower ``1/beta`` instead of 1
  (its reward pushes toward aligning).
- ``costly``: any other misreading: at least one agent cannot reach its goal (an individual goal read as a
  cooperative goal without its landmark, a cooperative goal read as another goal not covered above).
- ``unrewarded``: the leader's value of its best message for ``g`` is below :data:`UNREWARDED` (its own episodes
  on ``g`` have not been paid lately, e.g. a goal its policy does not solve yet): the follower's reading of that
  message is then no convention for ``g`` at all; counted apart whatever the two goals are.

A goal is *unread* by a follower when none of the messages decodes to it (no message's best goal is ``g``,
:func:`unread_goals`): every leader's ``g`` is then misread, whatever message it sends. With as many messages as
goals (the paper's M = 21 on 6 landmarks), a follower that reads one goal from two messages leaves another
unread, and giving the unread goal a message of its own takes that message from a goal read there: the
paper's deadlock (appendix "Effect of message size"). With more messages than goals some goal is read from
several messages, and one of those can be given over without losing any reading.

Beside each misreading, the game's own evidence: the follower's value of the cell it reads (``[g', m]``) and of
the aligned cell (``[g, m]``), running means of its rewards in those cells (0 for a cell never tried, or decayed).

    python -m torchrl_decimsap.analysis.misreadings docs/results/main_6landmarks/15_gcg_s3.run.json.gz
"""

from __future__ import annotations

import argparse

import torch

from ..goals import GoalSpace

KINDS = ("neutral", "risky follower", "timid follower", "costly", "unrewarded")

UNREWARDED = 0.01
"""A leader's value of its best message for a goal below this reads as "not paid on that goal"."""


def misreading_kind(goal_space: GoalSpace, goal: int, read: int) -> str:
    """The payoff kind (:data:`KINDS`, ``unrewarded`` aside) of goal ``goal`` read as ``read`` (indices)."""
    if goal == read:
        raise ValueError(f"goal {goal_space.names[goal]!r} read as itself is not a misreading")
    mine, theirs = goal_space.goals[goal] > 0, goal_space.goals[read] > 0
    coop_mine, coop_theirs = bool(goal_space.is_cooperative[goal]), bool(goal_space.is_cooperative[read])
    if not coop_mine and not coop_theirs:
        return "neutral"
    if not coop_mine and bool((mine & theirs).any()):
        return "risky follower"
    if coop_mine and not coop_theirs and bool((mine & theirs).any()):
        return "timid follower"
    return "costly"


def misreadings(matrices: torch.Tensor, goal_space: GoalSpace, unrewarded: float = UNREWARDED) -> list[dict]:
    """Every misread goal of ``matrices`` ``[N, G, M]`` (agents or a population's members), per ordered pair of
    distinct owners: ``leader``, ``follower``, ``goal`` and ``read`` (names), ``message``, ``kind``
    (:data:`KINDS`), ``leader_value`` (``C_l[g, m]``), ``read_value`` (``C_f[g', m]``) and ``aligned_value``
    (``C_f[g, m]``); by leader, follower, then goal."""
    C = torch.as_tensor(matrices, dtype=torch.float32)
    if C.dim() != 3 or C.shape[1] != goal_space.n_goals:
        raise ValueError(f"matrices must be [owners, {goal_space.n_goals} goals, messages], got {tuple(C.shape)}")
    best_message, best_goal = C.argmax(-1), C.argmax(-2)  # [N, G], [N, M]
    out = []
    for leader in range(C.shape[0]):
        for follower in range(C.shape[0]):
            if leader == follower:
                continue
            for g in range(goal_space.n_goals):
                m = int(best_message[leader, g])
                read = int(best_goal[follower, m])
                if read == g:
                    continue
                value = float(C[leader, g, m])
                kind = "unrewarded" if value < unrewarded else misreading_kind(goal_space, g, read)
                out.append({"leader": leader, "follower": follower, "goal": goal_space.names[g],
                            "read": goal_space.names[read], "message": m, "kind": kind, "leader_value": value,
                            "read_value": float(C[follower, read, m]), "aligned_value": float(C[follower, g, m])})
    return out


def unread_goals(matrices: torch.Tensor, goal_space: GoalSpace) -> list[list[str]]:
    """Per owner of ``matrices`` ``[N, G, M]`` as follower, the goals (names) that none of the messages decodes
    to (no column's best goal), in the goals' order."""
    C = torch.as_tensor(matrices, dtype=torch.float32)
    read = torch.zeros(C.shape[0], C.shape[1], dtype=torch.bool)
    read.scatter_(1, C.argmax(-2), True)  # [N, G]: some message decodes to the goal
    return [[goal_space.names[g] for g in range(C.shape[1]) if not read[n, g]] for n in range(C.shape[0])]


def greedy_alignment(matrices: torch.Tensor, goal_space: GoalSpace) -> float:
    """The training alignment (SPEC 7: among episodes with a cooperative goal, the share with the same goal) that
    greedy play of ``matrices`` would give: every ordered pair of distinct owners equally often as (leader,
    follower), every goal equally often as the leader's, the message and the follower's goal the best ones. An
    episode counts when the leader's goal or the follower's reading is cooperative, so a ``neutral`` misreading
    does not lower it; every other kind does. NaN without a counted episode (no cooperative goal)."""
    C = torch.as_tensor(matrices, dtype=torch.float32)
    best_message, best_goal = C.argmax(-1), C.argmax(-2)  # [N, G], [N, M]
    n = C.shape[0]
    read = best_goal[:, best_message].permute(1, 0, 2)  # [L, F, G]: follower F's reading of leader L's message
    goals = torch.arange(goal_space.n_goals)
    coop = goal_space.is_cooperative
    counted = coop[goals] | coop[read]
    pairs = ~torch.eye(n, dtype=torch.bool)
    counted, aligned = counted[pairs], (read == goals)[pairs]
    total = int(counted.sum())
    return float((aligned & counted).sum()) / total if total else float("nan")


def played_alignment(matrices: torch.Tensor, goal_space: GoalSpace, temperature: float) -> float:
    """The training alignment that play of ``matrices`` at ``temperature`` gives in expectation, as
    :func:`greedy_alignment` but with the game's own softmaxes (``m ~ softmax(C_l[g, :] / T)``, the follower's
    goal ``~ softmax(C_f[:, m] / T)``; SPEC 5) instead of their argmaxes: the pooled share of counted episodes
    that are aligned. Equal to the greedy value where every choice is near-certain; below it where the values'
    gaps are small against ``T`` (at beta 8 an individual goal pays 1/8, so its cells differ by at most 0.125,
    about 3.75 T at T = 1/30, and its messages are not near-certain). NaN without a counted episode."""
    C = torch.as_tensor(matrices, dtype=torch.float64)
    p_message = torch.softmax(C / temperature, -1)  # [N, G, M]: owner as leader, its goal's messages
    p_reading = torch.softmax(C / temperature, -2)  # [N, G, M]: owner as follower, its readings of a message
    taken = torch.einsum("lgm,fhm->lfgh", p_message, p_reading)  # [L, F, G, G']: P(follower takes h | goal g)
    coop = goal_space.is_cooperative
    counted = (coop[:, None] | coop[None, :]).to(C.dtype)  # [G, G']
    pairs = ~torch.eye(C.shape[0], dtype=torch.bool)
    taken = taken[pairs]  # [pairs, G, G']
    total = float((taken * counted).sum())
    aligned = float((torch.diagonal(taken, dim1=-2, dim2=-1) * torch.diagonal(counted)).sum())
    return aligned / total if total > 0 else float("nan")


def kind_counts(found: list[dict]) -> dict[str, int]:
    """How many misreadings of each kind (every kind of :data:`KINDS`, 0 where none)."""
    return {k: sum(f["kind"] == k for f in found) for k in KINDS}


def describe(f: dict) -> str:
    """One misreading as ``010000 -> 000100 (leader 0, follower 1, m 12; follower's values 0.42 / 0.00)``."""
    return (f"{f['goal']} -> {f['read']} (leader {f['leader']}, follower {f['follower']}, m {f['message']}; "
            f"follower's values {f['read_value']:.2f} read / {f['aligned_value']:.2f} aligned)")


def run_goal_space(config: dict) -> GoalSpace:
    """The goal space of a run's config (its targets, goal set and beta)."""
    from ..env_factory import config_goal_space

    return config_goal_space(config)


def run_misreadings(run) -> tuple[int, int, list[dict], float, float, list[list[str]]] | None:
    """``(env steps, matrix owners, misreadings, greedy alignment, played alignment, unread goals)`` of a gcg run's last
    snapshot (:func:`.aggregates.snapshots`; played at the run's ``coordinator.temperature``); None for a run
    without one (another strategy, or no snapshot yet)."""
    from .aggregates import snapshots

    record = snapshots(run)
    if record is None:
        return None
    last = len(record["snapshots"]) - 1
    matrices = torch.as_tensor(record["snapshots"][last])
    gs = run_goal_space(run.config)
    temperature = float((run.config.get("coordinator") or {}).get("temperature", 1 / 30))
    return (int(record["frames"][last]), matrices.shape[0], misreadings(matrices, gs), greedy_alignment(matrices, gs),
            played_alignment(matrices, gs, temperature), unread_goals(matrices, gs))


def unread_cell(unread: list[list[str]]) -> str:
    """``0 / 1 (follower 1: 000101)``: the number of unread goals per follower, and which."""
    named = "; ".join(f"follower {n}: {', '.join(u)}" for n, u in enumerate(unread) if u)
    return " / ".join(str(len(u)) for u in unread) + (f" ({named})" if named else "")


def measured(run) -> float:
    """The run's training alignment over its last 20 iterations (:func:`.aggregates._mean_last`)."""
    from .aggregates import _mean_last

    return _mean_last(run, "train/alignment")


EXAMPLES = 4
"""Misreadings listed per run in the report (the rest are counted)."""

SHOWN_FIRST = ("risky follower", "timid follower", "costly", "unrewarded", "neutral")
"""The order of the listed examples: the misreadings that lower alignment first, the neutral ones last."""


def misreading_lines(runs: list) -> list[str]:
    """The report's table "Misread goals at the end" over the gcg runs: per run the misread (goal, leader,
    follower) cells by kind, and the first :data:`EXAMPLES` of them (in the order of :data:`SHOWN_FIRST`)."""
    rows = [(r, found) for r in runs if (found := run_misreadings(r)) is not None]
    if not rows:
        return []
    lines = ["", "Misread goals at the end (gcg; `analysis/misreadings.py`): per run, the (goal, leader, follower) "
             "cells whose goal -> leader's best message -> follower's best goal returns another goal, by what the "
             "misreading pays against aligning: neutral (an individual goal read as another: both paid 1/beta "
             "either way), risky follower (an individual goal read as a cooperative goal holding its landmark: the "
             "follower paid 1 instead of 1/beta), timid follower (a cooperative goal read as one of its landmarks: "
             "the follower paid 1/beta instead of 1), costly (someone cannot reach its goal), unrewarded (the "
             "leader's value of its message below 0.01). The follower's values: its running mean reward in the cell "
             "it reads / in the aligned cell. Alignment if greedy: the training alignment that the greedy play of "
             "these matrices gives (every pair and goal equally often; neutral misreadings do not count in it); "
             "played: the same with the game's softmaxes at the run's temperature (below greedy where the values' "
             "gaps are small against it, as at beta 8); beside the run's own over its last 20 iterations. Unread "
             "goals: per follower, the goals that no message decodes to (every leader's such goal is misread; with "
             "as many messages as goals, the paper's deadlock).", "",
             "| run | env steps | cells | misread | " + " | ".join(KINDS) + " | alignment if greedy / played / "
             "measured | unread goals | examples |", "|---|---|---|---|" + "---|" * len(KINDS) + "---|---|---|"]
    for r, (frames, n, found, greedy, played, unread) in rows:
        gs = run_goal_space(r.config)
        counts = kind_counts(found)
        shown = sorted(found, key=lambda f: SHOWN_FIRST.index(f["kind"]))[:EXAMPLES]
        more = f"; {len(found) - len(shown)} more" if len(found) > len(shown) else ""
        lines.append(f"| {r.name} | {frames / 1e6:.1f} M | {n * (n - 1) * gs.n_goals} | {len(found)} | "
                     + " | ".join(str(counts[k]) for k in KINDS) + f" | {greedy:.3f} / {played:.3f} / {measured(r):.3f} | "
                     + unread_cell(unread) + " | "
                     + ("; ".join(describe(f) for f in shown) + more if found else "none") + " |")
    return lines


def main(argv: list[str] | None = None) -> None:
    from .runs import load_runs

    parser = argparse.ArgumentParser(prog="python -m torchrl_decimsap.analysis.misreadings", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("roots", nargs="+", help="run directories, exports or folders holding them")
    args = parser.parse_args(argv)
    try:
        runs = load_runs(*args.roots)
    except (FileNotFoundError, ValueError) as e:
        parser.exit(2, f"error: {e}\n")
    for r in runs:
        result = run_misreadings(r)
        if result is None:
            print(f"{r.name}: no gcg snapshot")
            continue
        frames, _, found, greedy, played, unread = result
        counts = ", ".join(f"{k} {v}" for k, v in kind_counts(found).items())
        print(f"{r.name} at {frames:,} env steps: {len(found)} misread cells ({counts}); alignment if greedy "
              f"{greedy:.3f}, played {played:.3f}, measured {measured(r):.3f} (last 20 iterations); unread goals "
              f"per follower {unread_cell(unread)}")
        for f in found:
            print(f"  {f['kind']:15s} {describe(f)}")


if __name__ == "__main__":
    main()
