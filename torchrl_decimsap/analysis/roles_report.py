"""The report's section on roles: in a population, which pairs of members fail a cooperative goal
although it is handed to both, and whether the two hold the same fixed role in it (``roles.json``,
:mod:`..training.roles`: per cooperative goal and ordered pair the success, and per member the share of its
episodes, with any partner, in which it stood mostly on each of the goal's two landmarks)."""

from __future__ import annotations

from .runs import Run

FAILING = 0.5
"""A pair fails a goal when fewer than this share of its episodes reach it (in either slot order)."""

FIXED = 0.8
"""A member holds a fixed role in a goal when, in at least this share of its episodes (with any partner, in either
slot), the goal landmark it stood on longest is the same one."""


def failing_pairs(table: dict, below: float = FAILING) -> list[tuple[str, int, int, float, float]]:
    """``(goal, slot-0 member, slot-1 member, success, same landmark)`` of each ordered pair whose success on a
    cooperative goal is below ``below``, by goal then pair."""
    out = []
    for name, t in table["goals"].items():
        for a, row in enumerate(t["success"]):
            for b, s in enumerate(row):
                if a != b and s == s and s < below:
                    out.append((name, a, b, s, t["same_landmark"][a][b]))
    return out


def failing_cells(table: dict, below: float = FAILING) -> set[tuple[str, int, int]]:
    """``(goal, a, b)`` with ``a < b`` for each pair of members that fails the goal in either slot order."""
    return {(g, min(a, b), max(a, b)) for g, a, b, _, _ in failing_pairs(table, below)}


def fixed_role_cells(table: dict, fixed: float = FIXED) -> set[tuple[str, int, int]]:
    """``(goal, a, b)`` with ``a < b`` for each pair of members that both hold the same fixed role in the goal
    (each at least ``fixed`` of its episodes on the same one of the goal's landmarks)."""
    out = set()
    for name, t in table["goals"].items():
        pref = t["preference"]
        for a in range(len(pref)):
            for b in range(a + 1, len(pref)):
                if any(pref[a][j] >= fixed and pref[b][j] >= fixed for j in range(len(pref[a]))):
                    out.add((name, a, b))
    return out


ROLE_KINDS = ("complementary", "flexible", "same")
"""How a pair of members stands in a goal: both hold fixed roles on different landmarks (``complementary``), on
the same one (``same``), or at least one of them holds none (``flexible``)."""


def role_kind(pref_a: list[float], pref_b: list[float], fixed: float = FIXED) -> str:
    """:data:`ROLE_KINDS` of a pair from the two members' preferences over the goal's landmarks."""
    role = lambda pref: next((j for j, p in enumerate(pref) if p >= fixed), None)  # noqa: E731
    a, b = role(pref_a), role(pref_b)
    if a is None or b is None:
        return "flexible"
    return "same" if a == b else "complementary"


def length_by_role(table: dict, fixed: float = FIXED, key: str = "length") -> dict[str, tuple[float, int]]:
    """Per :data:`ROLE_KINDS`: the mean episode length (env steps, over the episodes of both slot orders; ``key``
    ``"length"``: every episode, ``"length_success"``: the successful ones, each slot order weighted by its
    successes) over the (pair, goal) cells of that kind that have one,
    and how many cells; ``(nan, 0)`` for a kind without cells, and every kind so when the table has no lengths (a
    ``roles.json`` written before they were measured). The test of a hypothesis from the population
    study: that pairs without complementary fixed roles settle who takes which landmark during the episode, and
    so are slower."""
    cells: dict[str, list[float]] = {k: [] for k in ROLE_KINDS}
    for t in table["goals"].values():
        length, pref = t.get(key), t["preference"]
        if length is None:
            continue
        for a in range(len(pref)):
            for b in range(a + 1, len(pref)):
                # both orders play the same number of episodes: weigh by the episodes counted (their successes)
                weight = {(i, j): (t["success"][i][j] if key == "length_success" else 1.0) for i, j in ((a, b), (b, a))}
                pairs = [(length[i][j], weight[i, j]) for i, j in ((a, b), (b, a)) if length[i][j] == length[i][j]]
                total = sum(w for _, w in pairs)
                if pairs and total > 0:
                    cells[role_kind(pref[a], pref[b], fixed)].append(sum(v * w for v, w in pairs) / total)
    return {k: (sum(v) / len(v) if v else float("nan"), len(v)) for k, v in cells.items()}


def _length_cell(every: tuple[float, int], successful: tuple[float, int]) -> str:
    """``every episode / the successful ones (cells)``."""
    if every[1] == 0:
        return "n/a"
    return f"{every[0]:.1f} / " + ("n/a" if successful[1] == 0 else f"{successful[0]:.1f}") + f" ({every[1]})"


def role_lines(groups: dict[str, list[Run]]) -> list[str]:
    """Markdown: a row per run with ``roles.json`` (empty when none has it)."""
    runs = [r for rs in groups.values() for r in rs if r.roles is not None]
    if not runs:
        return []
    lines = ["", f"Roles in the cooperative goals (`roles.json`, `python -m torchrl_decimsap.training.roles <run>`): "
             f"each cooperative goal handed to both agents, per pair of members (a run without a population: its "
             f"two agents, in their own slots); a pair fails a goal below {FAILING} "
             f"success in either slot order; a member holds a fixed role when in at least {FIXED} of its episodes, "
             "with any partner and in either slot, the goal landmark it stood on longest is the same one (a "
             "property of the member, pooled over its partners: the table shows the two together, not that one "
             "causes the other):", "",
             "| run | method | seed | episodes per pair and goal | (pair, goal) cells | failing | same fixed role | "
             "failing and same fixed role | failing cells (goal: members) | episode length: complementary fixed "
             "roles | flexible | same fixed role |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        P, goals = r.roles["members"], r.roles["goals"]
        fails, fixed = failing_cells(r.roles), fixed_role_cells(r.roles)
        cells = "; ".join(f"{g}: {a}-{b}" for g, a, b in sorted(fails)) or "none"
        every, successful = length_by_role(r.roles), length_by_role(r.roles, key="length_success")
        lines.append(f"| {r.name} | {r.method} | {r.config.get('seed')} | {r.roles.get('episodes_per_pair')} | "
                     f"{P * (P - 1) // 2 * len(goals)} | "
                     f"{len(fails)} | {len(fixed)} | {len(fails & fixed)} | {cells} | "
                     + " | ".join(_length_cell(every[k], successful[k]) for k in ROLE_KINDS) + " |")
    lines += ["", "Episode length: the mean env steps of a (pair, goal) cell's episodes (both slot orders), every "
              "episode (a failed one counts the step limit) / the successful ones only, averaged over the cells "
              "whose two members hold complementary fixed roles (each fixed, on different landmarks), where at "
              "least one is flexible, or the same fixed role; in brackets the cells; n/a: none, or lengths not "
              "measured (a `roles.json` from before they were)."]
    return lines
