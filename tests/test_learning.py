"""A correct learner measurably improves the coordinated evaluation on an easy world; a broken one does not.

The world ("learning_strips", registered below): two landmarks, 90 px wide strips along the left and right walls
(x in [0, 90] and [310, 400], full height), 2 agents, the individual goals only (10: touch the left strip,
01: touch the right one), beta 2, episodes of 30 steps. Agents spawn at x in [108.5, 291.5] (the spawn box
[50, 350] minus the touch margin of the strips), 2.5-185.5 px from the goal's strip, with random headings: to
touch it within 30 steps an agent must turn toward it and push. Random actions (what an untrained network
gives) solve about 5-20 % of the evaluation episodes; the trained policies 70-90 %.

The test trains with the public API (compose_config -> train -> read_metrics) twice with the same seed: one batch
(its evaluation is the start: the policy after a single PPO update, still near random), and the full budget (its
evaluation is the end), and asserts that eval/reward_normalized rose by more than MARGIN = 0.3.

Measured while writing it (128 worlds, 2048 frames per batch, 25 batches = 51,200 frames, 4 epochs of 512-frame
minibatches, lr 1e-2; stochastic evaluation, 64 episodes per goal; about 10 s per seed on one core):
    seed    0     1     2     3     4     5     6     7     8     9
    start   0.125 0.117 0.109 0.094 0.195 0.156 0.102 0.117 0.062 0.102
    end     0.922 0.828 0.828 0.680 0.836 0.836 0.820 0.859 0.711 0.695
    gain    0.797 0.711 0.719 0.586 0.641 0.680 0.719 0.742 0.648 0.594
(in-process collection, collector.workers=0). Through one collection worker (the default: batches one update
stale, decoupled PPO objective), seeds 0 and 3: 0.102 -> 0.719 and 0.117 -> 0.492; with the stale batches and the
clip centred on the behaviour policy (algorithm.decoupled=never), 0.102 -> 0.445 and 0.117 -> 0.219 (2026-12-13).
With optimizer.step() removed the gain is exactly 0 on seeds 0-2 (the policy never changes and the evaluation
replays the same episodes). The world is easy on purpose: an individual goal counts when either agent touches
its strip, so even two agents that each head for one strip, whatever the goal, would solve it; what the test
proves is that PPO's updates move the policies toward reward, not goal-conditioning.
"""

import pytest

from torchrl_decimsap.envs import Landmark, Layout, register_layout
from torchrl_decimsap.hydra_config import compose_config
from torchrl_decimsap.training import train
from torchrl_decimsap.training.logging import read_metrics

LAYOUT = "learning_strips"
register_layout(Layout(LAYOUT, (Landmark((45, 200), (90, 400), (255, 0, 0)), Landmark((355, 200), (90, 400))),
                       max_steps=30), overwrite=True)

BATCH = 2048
BATCHES = 25
MARGIN = 0.3
SETTINGS = [f"env.layout={LAYOUT}", "env.max_steps=30", "env.goal_set=individual", "env.num_envs=128",
            "coordinator=independent", f"algorithm.frames_per_batch={BATCH}", "algorithm.minibatch_size=512",
            "algorithm.epochs=4", "algorithm.lr=1e-2", "model.hidden=32", "eval_episodes=64",
            "checkpoint_every=1000", "logger=none", "progress=false"]


def eval_reward(run_dir, seed, batches, workers, algorithm="ippo") -> float:
    cfg = compose_config(SETTINGS + [f"algorithm={algorithm}", f"collector.workers={workers}", f"seed={seed}", f"total_frames={batches * BATCH}", f"eval_every={batches}",
                                     f"run_dir={run_dir}"])
    train(cfg)
    evals = [r for r in read_metrics(run_dir) if r.get("eval/reward_normalized") is not None]
    assert [r["iteration"] for r in evals] == [batches]
    return evals[-1]["eval/reward_normalized"]


def learning_gain(tmp_path, seed, workers=0, algorithm="ippo") -> tuple[float, float]:
    start = eval_reward(tmp_path / f"start{seed}", seed, 1, workers, algorithm)
    end = eval_reward(tmp_path / f"end{seed}", seed, BATCHES, workers, algorithm)
    return start, end


@pytest.mark.parametrize("seed,workers", [(0, 0), (3, 0), (0, 1)])  # 3: the smallest gain of seeds 0-9 (0.586)
def test_ppo_improves_the_evaluation_reward(tmp_path, seed, workers):
    """eval/reward_normalized after 25 batches minus after 1 batch > MARGIN (0.3). The normalised reward here is
    the success rate: both agents get 1/beta when either touches the goal's strip, the best group reward is
    2/beta, so each episode scores 1 or 0 and the measure is the share of the 128 evaluation episodes solved."""
    start, end = learning_gain(tmp_path, seed, workers)
    assert end - start > MARGIN, (start, end)


@pytest.mark.parametrize("algorithm", ["mappo", "mappo_local"])
def test_ctde_critics_learn_too(tmp_path, algorithm):
    """The same gain through the CTDE critics (seed 0, in-process collection; measured 2026-12-24: mappo 0.070 ->
    0.672, mappo_local 0.148 -> 0.922). A critic that reads the agent's own action still gained 0.41 here on this
    easy world (and nothing in 15 M env steps of study e'): ``tests/test_ctde_critics.py`` tests that directly."""
    start, end = learning_gain(tmp_path, 0, 0, algorithm)
    assert end - start > MARGIN, (start, end)
