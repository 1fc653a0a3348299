"""Where a report's runs come from, as lines under its table: the code commits they were made with and the runs
that are branches of others (``python -m torchrl_decimsap.branch``), both read from each run's ``provenance.json``
(:mod:`..training.provenance`)."""

from __future__ import annotations

from pathlib import Path

from .runs import Run


def branches_lines(runs: list[Run]) -> list[str]:
    """Which runs are branches (``python -m torchrl_decimsap.branch``), of what, where and with which changes."""
    def said(b: dict) -> str:
        changes = ", ".join(b["changes"]) or "no change"
        reseed = f", reseed {b['reseed']}" if b.get("reseed") else ""
        return f"from {Path(b['run']).name} at {b['frames']:,} env steps ({changes}{reseed})"

    branched = [r for r in runs if r.branches]
    if not branched:
        return []
    lines = ["", "Branches (their rows up to the branch are their source's):", "",
             *(f"- {r.name}: " + "; then ".join(said(b) for b in r.branches) for r in branched)]
    shared: dict[tuple, list[str]] = {}
    for r in runs:
        shared.setdefault((r.method, r.config.get("seed")), []).append(r.name)
    for (method, seed), names in shared.items():
        if len(names) > 1:  # --reseed replicates keep their config's seed and share their history up to the branch
            lines.append(f"- {method}: {', '.join(names)} share seed {seed} and are counted as {len(names)} seeds "
                         f"in its intervals, although they share their history up to the branch")
    return lines


def provenance_line(runs: list[Run]) -> str:
    """The code the runs were made with (``provenance.json``: the commit of each start and resume): ``all 3 runs
    at commit 7daae1b`` or the distinct commits with how many runs have a start at each; resumed at another
    commit and modified work trees (``dirty``) are flagged."""
    counts: dict[str, int] = {}
    for r in runs:
        for c in r.commits or ["unknown"]:
            counts[c] = counts.get(c, 0) + 1
    short = lambda c: c[:7] if c != "unknown" else "unknown (no git checkout or no provenance)"  # noqa: E731
    plural = lambda n: f"{n} run" + ("" if n == 1 else "s")  # noqa: E731
    if len(counts) == 1:
        line = f"Code: all {plural(len(runs))} at commit {short(next(iter(counts)))}"
    else:
        line = "Code: " + ", ".join(f"commit {short(c)} ({plural(n)})" for c, n in counts.items())
    mixed = [r for r in runs if len(r.commits) > 1]
    if mixed:
        line += "; resumed at another commit than started: " + ", ".join(
            f"{r.name} ({' -> '.join(c[:7] for c in r.commits)})" for r in mixed)
    dirty = sum(r.dirty is True for r in runs)
    unknown = sum(r.dirty is None for r in runs)
    if dirty:
        line += f"; **from a modified work tree**: {dirty} of {len(runs)} runs (not reproducible from the commit alone)"
    if unknown:
        line += f"; work tree state unknown for {plural(unknown)}"
    return line + "."
