"""Branches: a run's last checkpoint continued under a changed config, in a new run directory.

    python -m torchrl_decimsap.branch <run dir> <new run dir> key=value [key=value ...] [--reseed K] [--no-train]
    e.g.  python -m torchrl_decimsap.branch runs/gcg_b8_s0 runs/gcg_b8_s0_T120 \\
              coordinator.temperature=0.008333 total_frames=46600000

What a knob does to a trained run, without training it again from the start (docs/RESULTS.md: the
game's temperature against 1/beta, the policies' learning rate). The source is only read. The new directory gets
its checkpoint, its metrics up to it, its provenance with one more record (``branched_from``: the source, the
iteration and env steps, the changed keys, ``reseed``) and the changed ``config.yaml``; training then continues
there as ``resume=true`` would, to the new ``total_frames``, which must exceed the checkpoint's env steps. Given
again with the same arguments, the command continues an interrupted branch.

Any key may change but those of :data:`FIXED`; a change that the checkpoint's state does not fit (wider
networks, another goal space under gcg) is refused, naming it, before anything is written. Under gcg
``coordinator.messages`` may grow (:func:`with_messages`: the new messages' cells start at the game's initial
value, as cells never played; a test of the paper's deadlock at M = G, appendix "Effect of message size"), not
shrink. The values the
checkpoint holds itself (the optimiser's ``algorithm.lr``, the loss's coefficients, GAE's gamma and lambda, the
KL coefficient: :data:`HELD`) are set to the new ones. ``--reseed K`` (K > 0)
replaces every random stream (trainer, env, PPO, goals, the coordinator's, collection workers') by one seeded
from K, so that branches of one checkpoint are replicates; the default 0 keeps the source's streams.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import torch
from omegaconf import OmegaConf

from .config import ConfigError, TrainConfig
from .config_files import load_config, to_train_config, typed
from .training.checkpoint import load_checkpoint, save_checkpoint
from .training.collection import _from_bytes, _to_bytes
from .training.components import build, restore
from .training.provenance import provenance
from .training.logging import read_metrics, write_metrics
from .training.run_dir import CHECKPOINT, CONFIG, PROVENANCE, RunRefused, config_differences

FIXED = {
    "seed": "a branch continues the source's random streams; --reseed K gives replicates",
    "coordinator.strategy": "the coordinator's learned state belongs to its strategy",
    "env.n_agents": "the networks and the goal assignments are per agent",
    "population": "the networks are per member",
    "algorithm.name": "the critic's inputs differ between IPPO and MAPPO",
    "model.name": "the networks differ",
    "collector.workers": "the checkpoint holds one random stream per collection worker",
    "env.num_envs": "the coordinator keeps state per world",
    "model.activation": "the trained weights belong to their activation",
}
"""Keys a branch may not change, and why."""
HELD = {"algorithm.kl_coeff": "kl_coeff", "algorithm.entropy_coeff": "loss.entropy_coeff",
        "algorithm.critic_coeff": "loss.critic_coeff", "algorithm.clip_epsilon": "loss.clip_epsilon",
        "algorithm.gamma": "loss._value_estimator.gamma", "algorithm.gae_lambda": "loss._value_estimator.lmbda"}
"""Config keys whose values the learner's saved state holds (a resume restores them): a branch writes its new
values there (the adaptive KL coefficient only when it is changed)."""
_GENERATOR_BYTES = torch.Generator().get_state().numel()


def branched_config(stored: TrainConfig, overrides: list[str]) -> TrainConfig:
    """``stored`` with the dotted ``key=value`` overrides, validated; raises :class:`ConfigError`."""
    bad = [o for o in overrides if "=" not in o or o.startswith(("+", "~"))]
    if bad:
        raise ConfigError(f"{', '.join(bad)}: a branch takes key=value overrides of the run's config "
                          f"(e.g. coordinator.temperature=0.01 algorithm.lr=0.003 total_frames=20000000)")
    base = OmegaConf.structured(stored)
    groups = [o for o in overrides if OmegaConf.is_dict(base.get(o.split("=")[0]))]
    if groups:
        raise ConfigError(f"{', '.join(groups)}: a branch changes keys of the run's config (e.g. "
                          f"coordinator.temperature=0.01), not whole groups such as a preset or a strategy")
    try:
        merged = OmegaConf.merge(OmegaConf.to_container(base), OmegaConf.from_dotlist(overrides))
        cfg = to_train_config(typed(merged))
    except ConfigError:
        raise
    except Exception as error:  # an unknown key or a value of the wrong type (OmegaConf's own message)
        raise ConfigError(f"{' '.join(overrides)}: {str(error).splitlines()[0]}") from None
    changed = {d.split(":")[0] for d in config_differences(stored, cfg)}
    fixed = [f"{key} ({FIXED[key]})" for key in FIXED if key in changed]
    if fixed:
        raise ConfigError(f"a branch cannot change {'; '.join(fixed)}")
    if "coordinator.messages" in changed and cfg.coordinator.messages < stored.coordinator.messages:
        raise ConfigError(f"coordinator.messages={cfg.coordinator.messages}: a branch may add messages to the "
                          f"run's {stored.coordinator.messages}, not remove them (their learned cells would be lost)")
    return cfg


def with_messages(state: dict, cfg: TrainConfig) -> dict:
    """The checkpoint with the gcg matrices ``[owners, G, M]`` widened to ``cfg``'s messages, the new columns at
    ``coordinator.initial_value`` (0, the paper's start); the learned cells and the episodes in flight (their
    messages all below the old M) are kept."""
    coordinator = dict(state["coordinator"])
    old = coordinator["strategy.matrices"]
    new = torch.full((*old.shape[:2], cfg.coordinator.messages), float(cfg.coordinator.initial_value), dtype=old.dtype)
    new[..., : old.shape[-1]] = old
    coordinator["strategy.matrices"] = new
    return {**state, "coordinator": coordinator}


def reseeded(state: dict, k: int) -> dict:
    """The checkpoint with every generator state replaced by one seeded from ``k`` and its place in the state."""
    count = 0

    def fresh(x):
        nonlocal count
        if isinstance(x, dict):
            return {key: fresh(v) for key, v in x.items()}
        if isinstance(x, list):
            return [fresh(v) for v in x]
        if isinstance(x, bytes):  # a collection worker's streams
            return _to_bytes(fresh(_from_bytes(x)))
        if isinstance(x, torch.Tensor) and x.dtype == torch.uint8 and x.numel() == _GENERATOR_BYTES:
            count += 1
            return torch.Generator().manual_seed(1_000_003 * k + count).get_state()
        return x

    state = {**state, "rng": fresh(state["rng"])}
    state["coordinator"] = {**state["coordinator"], "_extra_state": fresh(state["coordinator"]["_extra_state"])}
    return state


def with_changes(state: dict, cfg: TrainConfig, changed: set[str]) -> dict:
    """The checkpoint with the changed knobs that it holds itself set to the config's values."""
    learner = dict(state["learner"])
    for key, name in HELD.items():
        if key in changed:
            learner[name] = torch.full_like(learner[name], float(getattr(cfg.algorithm, key.split(".")[1])))
    optimizer = {**state["optimizer"],
                 "param_groups": [{**g, "lr": cfg.algorithm.lr} for g in state["optimizer"]["param_groups"]]}
    return {**state, "learner": learner, "optimizer": optimizer}


def _record(src: Path, state: dict, changes: list[str], reseed: int) -> dict:
    return {"run": str(src.resolve()), "iteration": state["iteration"], "frames": state["frames"],
            "changes": changes, "reseed": reseed}


def _branch_of(out: Path) -> dict | None:
    path = out / PROVENANCE
    records = json.loads(path.read_text()) if path.exists() else []
    return next((r["branched_from"] for r in reversed(records) if "branched_from" in r), None)


def branch(src: str | Path, out: str | Path, overrides: list[str], reseed: int = 0, train: bool = True) -> dict:
    """Make (or continue) the branch of ``src`` in ``out``; returns ``run_dir``, ``branched_from`` and, when
    trained, the training's ``final`` and ``summary``. Every check runs before anything is written."""
    src, out = Path(src), Path(out)
    missing = [name for name in (CONFIG, CHECKPOINT) if not (src / name).is_file()]
    if missing:
        raise RunRefused(f"{src} holds no {' or '.join(missing)}: a branch starts from a run directory's last "
                         f"checkpoint (an export under docs/results/ has none)")
    if reseed < 0:
        raise ConfigError(f"--reseed {reseed}: K must be >= 0 (0 keeps the source's random streams)")
    stored = load_config(src / CONFIG)
    cfg = branched_config(stored, overrides)
    cfg.run_dir, cfg.resume, cfg.overwrite = str(out), True, False
    state = load_checkpoint(src)
    if cfg.total_frames <= state["frames"]:
        raise ConfigError(f"total_frames={cfg.total_frames}: a branch trains beyond its checkpoint, at "
                          f"{state['frames']} env steps of {src}; give total_frames=<more>")
    record = _record(src, state, config_differences(stored, cfg), reseed)
    if out.exists() and any(out.iterdir()):  # a run, a branch, or anything else
        made = _branch_of(out)
        same = ("run", "changes", "reseed")  # the source may have trained on since: the branch has its own checkpoint
        if made is None or any(made.get(k) != record[k] for k in same):
            raise RunRefused(f"{out} is not empty and holds no branch of {src} with these changes "
                             f"({', '.join(record['changes']) or 'none'}, reseed {reseed}); pick another directory")
        record = made
    else:
        changed = {d.split(":")[0] for d in record["changes"]}
        state = with_changes(reseeded(state, reseed) if reseed else state, cfg, changed)
        if "coordinator.messages" in changed:
            state = with_messages(state, cfg)
        try:  # the checkpoint must fit the new config, before anything is written
            restore(build(cfg), state, cfg.algorithm.lr)
        except (RuntimeError, KeyError, ValueError) as error:
            lines = [line.strip() for line in str(error).splitlines() if line.strip()]
            detail = next((line for line in lines if any(w in line for w in ("size mismatch", "Missing key",
                                                                              "Unexpected key"))), lines[0] if lines else "")
            raise RunRefused(f"the checkpoint of {src} does not fit the changes ({', '.join(record['changes'])}): "
                             f"its networks or coordinator have other shapes ({detail[:160]})") from None
        _write(src, out, state, cfg, record)
    result = {"run_dir": str(out), "branched_from": record}
    if train:
        from .training.trainer import train as run

        result.update(run(cfg))
    return result


def _write(src: Path, out: Path, state: dict, cfg: TrainConfig, record: dict) -> None:
    """The branch's directory, made beside ``out`` and moved there whole: a killed branch leaves no half of one."""
    tmp = out.with_name(f".{out.name}.branching")
    shutil.rmtree(tmp, ignore_errors=True)  # a killed earlier attempt's (never a run: runs are not named so)
    tmp.mkdir(parents=True)
    write_metrics(tmp, [r for r in read_metrics(src) if r["iteration"] <= state["iteration"]])
    if (src / "snapshots.pt").exists():
        shutil.copy2(src / "snapshots.pt", tmp / "snapshots.pt")
    save_checkpoint(tmp, state)
    records = json.loads((src / PROVENANCE).read_text()) if (src / PROVENANCE).exists() else []
    (tmp / PROVENANCE).write_text(json.dumps([*records, {**provenance(), "branched_from": record}], indent=1))
    (tmp / CONFIG).write_text(OmegaConf.to_yaml(OmegaConf.structured(cfg)))
    if out.exists():
        out.rmdir()  # empty (checked above)
    tmp.rename(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m torchrl_decimsap.branch", description=__doc__.split("\n")[0])
    parser.add_argument("source", help="a run directory (its config.yaml and checkpoint.pt are read)")
    parser.add_argument("out", help="the branch's run directory (new or empty; or this branch, to continue it)")
    parser.add_argument("overrides", nargs="*", help="key=value changes of the run's config")
    parser.add_argument("--reseed", type=int, default=0, metavar="K", help="replace every random stream (K > 0)")
    parser.add_argument("--no-train", action="store_true", help="write the branch, do not train it")
    args = parser.parse_args(argv)
    try:
        result = branch(args.source, args.out, args.overrides, args.reseed, train=not args.no_train)
    except ConfigError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    changes = ", ".join(result["branched_from"]["changes"]) or "no change"
    print(f"{result['run_dir']}: branch of {args.source} at {result['branched_from']['frames']} env steps ({changes})")
    if result.get("summary"):
        print(result["summary"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
