"""Where a run's batches come from: the learner's own process, or collection workers one batch ahead.

``collector.workers=0`` (:class:`InProcessCollection`): TorchRL's :class:`~torchrl.collectors.Collector` in the
learner's process; batch k+1 is collected after update k, with its weights (collection and learning take turns).

``collector.workers=N >= 1`` (:class:`WorkerCollection`): N processes, each a TorchRL ``Collector`` over its
share of the worlds (``env.num_envs / N``), with its own env stack, coordinator and policy. Learning stays in the
learner's process (PPO, the coordinator's :meth:`~torchrl_decimsap.transforms.GoalCoordinator.update`, the
evaluation). The schedule has a fixed staleness of one batch::

    request batch 1 (weights 0)
    receive batch 1 -> request batch 2 (weights 0) -> update 1 on batch 1 (while batch 2 is collected)
    receive batch 2 -> request batch 3 (weights 1) -> update 2 on batch 2 ...

so batch k+1 is always collected with the policy weights and the coordinator's learned state (the game's
matrices, the samplers' statistics: :meth:`~torchrl_decimsap.transforms.GoalCoordinator.learned_state`) after
update k-1, applied between batches (PPO then uses the decoupled objective, :mod:`torchrl_decimsap.learners.ppo`;
``collector.overlap=false``: the learner waits for each batch, collected with its latest weights). What a worker
computes depends only on what it is sent and on its own
random streams (``stream_seed(seed, name, worker=w)``), so the same seed and the same number of workers give
the same run. TorchRL's multi-process collectors were not taken as they are: the synchronous one waits while
the learner learns and the asynchronous one hands out whichever batch is ready first (timing-dependent); here
the processes and the schedule are ours and the collection inside each worker is TorchRL's.

Resume: every worker's random streams as they were after the checkpoint's batch are restored; the episodes in
flight restart (as in-process), and the first batch after a resume is collected with the checkpoint's weights
(one update fresher than in the uninterrupted run).

A worker exits when the learner's process ends, however it ends: the kernel kills it when its parent dies
(``PR_SET_PDEATHSIG`` on Linux), and anywhere else it ends at its next message, when the pipe is closed.
"""

from __future__ import annotations

import io
import math
import multiprocessing as mp
import os
import signal
import sys
import time
import traceback
from contextlib import contextmanager
from typing import Iterator

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector

from ..config import TrainConfig
from ..seeding import stream_seed
from ..env_factory import is_factory
from .components import Collection, Components, build_collection, set_stack_rng_state, stack_rng_state

WAIT_S = 1.0
"""How often the learner checks that its workers are alive while it waits for a batch."""


def make_collection(cfg: TrainConfig, c: Components, frames_to_collect: int, worker_rng: list | None = None):
    """The batch source of a run: :class:`InProcessCollection` or :class:`WorkerCollection`."""
    if cfg.collector.workers == 0:
        return InProcessCollection(cfg, c, frames_to_collect)
    return WorkerCollection(cfg, c, frames_to_collect, worker_rng)


class InProcessCollection:
    """TorchRL's ``Collector`` in the learner's process; batch k+1 uses the weights after update k."""

    def __init__(self, cfg: TrainConfig, c: Components, frames_to_collect: int):
        fpb = cfg.algorithm.frames_per_batch
        self._collector = Collector(c.env, c.policy, frames_per_batch=fpb, total_frames=max(frames_to_collect, fpb),
                                    auto_register_policy_transforms=False)

    def __iter__(self) -> Iterator[TensorDictBase]:
        for batch in self._collector:
            yield batch
            self._collector.update_policy_weights_()

    def rng_states(self) -> None:
        return None  # the in-process streams are in the run's own rng state

    def shutdown(self) -> None:
        self._collector.shutdown()


class WorkerCollection:
    """``cfg.collector.workers`` collection processes, one batch ahead of the learner (see the module's text)."""

    def __init__(self, cfg: TrainConfig, c: Components, frames_to_collect: int, worker_rng: list | None = None):
        n = cfg.collector.workers
        self.cfg, self.c, self.device = cfg, c, torch.device(cfg.device)
        self.batches = math.ceil(frames_to_collect / cfg.algorithm.frames_per_batch)
        worker_cfg = _on_cpu(cfg)
        ctx = mp.get_context("spawn")
        self._conns, self._procs, self._shared = [], [], [None] * n
        self.stats: list[dict] = [{} for _ in range(n)]
        """Per worker, after its last batch: ``collect_s`` (its time collecting it) and ``peak_rss_mb``."""
        self._rng: list = list(worker_rng) if worker_rng is not None and len(worker_rng) == n else [None] * n
        # the strategy and sampler objects as they are now (a plugin too), as a copy: objects with tensors sent as
        # process arguments would share their memory with the learner's
        layout = None if is_factory(cfg.env) else c.env.base_env.layout  # a layout registered at run time too
        pieces = _to_bytes({"strategy": c.coordinator.strategy, "sampler": c.coordinator.sampler, "layout": layout})
        try:
            for w in range(n):
                here, there = ctx.Pipe()
                proc = ctx.Process(target=_work, args=(there, worker_cfg, w, n, pieces, self._rng[w]),
                                   name=f"decimsap-collector-{w}", daemon=True)
                with _standard_start_method():
                    proc.start()
                there.close()
                self._conns.append(here)
                self._procs.append(proc)
        except BaseException:
            self.shutdown()
            raise

    # ------------------------------------------------------------------------------------------ schedule
    def __iter__(self) -> Iterator[TensorDictBase]:
        if self.batches <= 0:
            return
        if not self.cfg.collector.overlap:  # each batch with the latest weights, the learner waiting
            for _ in range(self.batches):
                self._request()
                yield self._receive()
            return
        self._request()
        for k in range(self.batches):
            batch = self._receive()
            if k + 1 < self.batches:
                self._request()  # with the weights and coordinator state of the last update (k-1)
            yield batch

    def _request(self) -> None:
        message = ("collect", _to_bytes({"policy": self.c.policy.state_dict(),
                                         "coordinator": self.c.coordinator.learned_state()}))
        for conn in self._conns:
            conn.send(message)

    def _receive(self) -> TensorDictBase:
        parts = []
        for w, conn in enumerate(self._conns):
            kind, payload, rng, self.stats[w] = self._get(w, conn)
            if payload is not None:  # the first batch: the worker's shared-memory buffer itself
                self._shared[w] = payload
            self._rng[w] = rng
            parts.append(self._shared[w])
        batch = torch.cat(parts, 0)  # a copy: the workers refill their buffers with the next batch
        return batch.to(self.device) if self.device.type != "cpu" else batch

    def _get(self, w: int, conn):
        while not conn.poll(WAIT_S):
            if not self._procs[w].is_alive():
                raise RuntimeError(f"collection worker {w} died (exit code {self._procs[w].exitcode})")
        try:
            message = conn.recv()
        except EOFError:
            raise RuntimeError(f"collection worker {w} closed its pipe (exit code {self._procs[w].exitcode})") from None
        if message[0] == "error":
            raise RuntimeError(f"collection worker {w} failed:\n{message[1]}")
        return message

    def rng_states(self) -> list:
        """Every worker's random streams after its last batch (bytes; restored by a resume)."""
        return list(self._rng)

    def shutdown(self) -> None:
        for conn in self._conns:
            try:
                conn.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for proc in self._procs:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()
                proc.join()
        for conn in self._conns:
            conn.close()
        self._conns, self._procs = [], []


@contextmanager
def _standard_start_method():
    """A spawned child is told the parent's default start method; in a joblib (loky) worker, e.g. a job of the
    local sweep launcher, that is ``loky``, which a plain child cannot set: tell it ``spawn`` instead."""
    default = mp.context._default_context
    saved = default._actual_context
    if mp.get_start_method(allow_none=True) not in mp.get_all_start_methods():
        default._actual_context = mp.get_context("spawn")
    try:
        yield
    finally:
        default._actual_context = saved


def _on_cpu(cfg: TrainConfig) -> TrainConfig:
    """Workers collect on the CPU, whatever device the learner uses."""
    import copy

    worker_cfg = copy.deepcopy(cfg)
    worker_cfg.device = "cpu"
    return worker_cfg


def _to_bytes(obj) -> bytes:
    """A copy of tensors (any nesting) as bytes: what is sent can never change under the receiver."""
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return buffer.getvalue()


def _from_bytes(data: bytes):
    return torch.load(io.BytesIO(data), map_location="cpu", weights_only=False)


# ---------------------------------------------------------------------------------------------- the worker
def _die_with_parent() -> None:
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() == 1:  # the learner died before the line above ran
        os._exit(0)


def _peak_rss_mb() -> float:
    try:
        import resource
    except ImportError:  # not on Windows
        return 0.0
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kb / 1024 / (1024 if sys.platform == "darwin" else 1)


def worker_rng_state(col: Collection) -> bytes:
    """One worker's random streams: torch's (its policy's draws), its env stack's and its coordinator's."""
    return _to_bytes({"torch": torch.get_rng_state(), **stack_rng_state(col.env),
                      "coordinator": col.coordinator.generator.get_state()})


def set_worker_rng_state(col: Collection, data: bytes) -> None:
    state = _from_bytes(data)
    torch.set_rng_state(state["torch"])
    set_stack_rng_state(col.env, state)
    col.coordinator.generator.set_state(state["coordinator"])


def _work(conn, cfg: TrainConfig, w: int, n: int, pieces: bytes, rng: bytes | None) -> None:
    """One collection worker: on each ``collect`` message, take the weights and coordinator state it carries,
    collect this worker's share of a batch into its shared-memory buffer and say so."""
    _die_with_parent()
    collector = None
    try:
        if cfg.threads > 0:
            torch.set_num_threads(cfg.threads)
        num_envs = cfg.env.num_envs // n
        pieces = _from_bytes(pieces)
        col = build_collection(cfg, num_envs, worker=w, **pieces)
        torch.manual_seed(stream_seed(cfg.seed, "init", w))
        if rng is not None:
            set_worker_rng_state(col, rng)
        collector = Collector(col.env, col.policy, frames_per_batch=cfg.algorithm.frames_per_batch // n,
                              total_frames=-1, auto_register_policy_transforms=False)
        batches, shared = iter(collector), None
        while True:
            kind, payload = conn.recv()
            if kind == "close":
                break
            state = _from_bytes(payload)
            col.policy.load_state_dict(state["policy"])
            col.coordinator.load_learned_state(state["coordinator"])
            start = time.perf_counter()
            batch = next(batches)
            stats = {"collect_s": time.perf_counter() - start, "peak_rss_mb": _peak_rss_mb()}
            if shared is None:
                shared = batch.clone().share_memory_()
                conn.send(("batch", shared, worker_rng_state(col), stats))
            else:
                shared.update_(batch)
                conn.send(("batch", None, worker_rng_state(col), stats))
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        pass  # the learner is gone
    except BaseException:
        try:
            conn.send(("error", traceback.format_exc()))
        except (BrokenPipeError, OSError):
            pass
    finally:
        if collector is not None:
            collector.shutdown()
        conn.close()


__all__ = ["InProcessCollection", "WorkerCollection", "make_collection"]
