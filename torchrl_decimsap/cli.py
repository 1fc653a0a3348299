"""decimsap: one command for every tool of the package, one subcommand per tool.

    decimsap train coordinator=gcg beta=4          # = python -m torchrl_decimsap.train ... (Hydra, arguments untouched)
    decimsap train -m seed=0,1,2 hydra/launcher=slurm
    decimsap report docs/results/main_6landmarks/ --out report.md
    decimsap <subcommand> --help                   # the tool's own options

Each subcommand hands the rest of the command line to the tool's own ``main`` (argparse, or Hydra for ``train``),
so ``decimsap X ...`` and ``python -m <X's module> ...`` take the same arguments. Tools are imported only when
run, so ``decimsap --help`` is quick.
"""

from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS: dict[str, tuple[str, str]] = {
    "train": ("torchrl_decimsap.train", "train or resume a run or a sweep (Hydra: overrides, -m, launchers)"),
    "report": ("torchrl_decimsap.analysis.report", "a markdown report with figures from runs or exports"),
    "export": ("torchrl_decimsap.analysis.export", "compact exports of runs, for committing a study"),
    "continue": ("torchrl_decimsap.continue_sweep", "continue a sweep from its exports, on any machine"),
    "compare": ("torchrl_decimsap.analysis.compare_studies", "two studies side by side (gaps to a reference)"),
    "misreadings": ("torchrl_decimsap.analysis.misreadings", "what gcg's followers make of the leaders' messages"),
    "branch": ("torchrl_decimsap.branch", "continue a trained run with changed settings, in a new directory"),
    "record": ("torchrl_decimsap.training.record", "a GIF of a trained run's episode"),
    "cross-play": ("torchrl_decimsap.training.cross_play", "a population's members paired with each other"),
    "roles": ("torchrl_decimsap.training.roles", "who takes which landmark of each cooperative goal"),
    "goal-pair-values": ("torchrl_decimsap.training.goal_pair_values", "the critics' values per pair of goals"),
    "standin": ("torchrl_decimsap.coordination.standin", "the Goal-coordination game alone, with stand-in rewards"),
    "bench": ("torchrl_decimsap.bench", "env and training throughput"),
    "demo": ("torchrl_decimsap.demo", "random actions in an episode, rendered to a GIF"),
}
"""Subcommand -> (the module whose ``main`` it runs, what it does)."""


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="decimsap", description=__doc__.split("\n\n")[0],
                                  epilog="'decimsap <subcommand> --help' shows a subcommand's own options.")
    sub = top.add_subparsers(dest="command", required=True, metavar="<subcommand>")
    for name, (module, text) in COMMANDS.items():
        command = sub.add_parser(name, help=text, description=f"{text} (python -m {module})", add_help=False)
        command.add_argument("args", nargs=argparse.REMAINDER, help="passed to the tool as they are")
    return top


def main(argv: list[str] | None = None) -> int | None:
    argv = sys.argv[1:] if argv is None else list(argv)
    parsed = parser().parse_args(argv[:1])
    rest = argv[1:]
    module = importlib.import_module(COMMANDS[parsed.command][0])
    if parsed.command == "train":  # Hydra reads sys.argv itself
        sys.argv = [f"decimsap {parsed.command}", *rest]
        return module.main()
    result = module.main(rest)
    return result if isinstance(result, int) else None


if __name__ == "__main__":
    sys.exit(main())
