"""The authors' measure (SPEC 6 "The authors' measure"): its constant, its pooling over a fixed step budget, the
fixed-budget evaluation on a real env (counted and dropped episodes, auto-reset, recurrent state, random streams)
and its training-time twin. landmarks3 goal order: 100, 010, 001, 110, 101, 011 (0-2 individual, 3-5 cooperative).
"""

import math
import tempfile

import pytest
import torch
from tensordict import TensorDict

from scripted import A, FREE, FREE2, NULL, FixedActions, pin_spawn
from torchrl_decimsap import keys
from torchrl_decimsap.config import TrainConfig
from torchrl_decimsap.goals import GoalSpace
from torchrl_decimsap.learners import make_actor
from torchrl_decimsap.measures import authors_constant, authors_normalized_reward, training_measures
from torchrl_decimsap.training.authors_evaluation import AuthorsEvaluator, authors_evaluator
from torchrl_decimsap.training.evaluation import CoordinatedEvaluator


# ------------------------------------------------------------------------------------------- the constant
@pytest.mark.parametrize("landmarks, beta, goal_set, n_agents, expected", [
    (6, 2.0, "all", 2, 12 / 7),       # 2 (6/21/2 + 15/21)
    (3, 2.0, "all", 2, 1.5),          # 2 (3/6/2 + 3/6)
    (6, 2.0, "cooperative", 2, 2.0),  # cooperative goals only
    (3, 2.0, "cooperative", 2, 2.0),
    (3, 4.0, "all", 2, 1.25),         # 2 (3/6/4 + 3/6)
    (6, 8.0, "all", 2, 2 * (6 / 21 / 8 + 15 / 21)),
    (3, 2.0, "individual", 2, 1.0),   # 2 / beta
    (3, 2.0, "all", 3, 2.25),         # N times the mean best reward of one agent
])
def test_authors_constant(landmarks, beta, goal_set, n_agents, expected):
    gs = GoalSpace(landmarks, beta=beta, goal_set=goal_set)
    assert authors_constant(gs, n_agents) == pytest.approx(expected, abs=1e-9)


# --------------------------------------------------------------------------------- pooling over the budget
def test_pooling_weighs_quickly_solved_goals_more():
    """SPEC 6's example: 6 landmarks, beta 2, every goal solved, individual episodes of 20 steps, cooperative ones
    of 40: in 5,000 steps per goal, 250 episodes of group reward 1 per individual goal, 125 of group reward 2 per
    cooperative goal. Pooled: (6*250*1 + 15*125*2) / (6*250 + 15*125) / (12/7) = 0.9074, below 1 although every
    goal is solved; averaging per goal first would give 1 (our measure's value)."""
    gs = GoalSpace(6, beta=2.0)
    episodes = torch.where(gs.is_cooperative, 125, 250)
    group_reward = episodes * 2 * gs.rewards  # the sum over each goal's episodes of the group reward N * reward
    value = authors_normalized_reward(group_reward, episodes, authors_constant(gs, 2))
    assert value == pytest.approx((6 * 250 + 15 * 125 * 2) / (6 * 250 + 15 * 125) / (12 / 7), abs=1e-9)
    assert value == pytest.approx(0.9074, abs=1e-4)
    per_goal_first = (group_reward / episodes).mean() / authors_constant(gs, 2)
    assert per_goal_first == pytest.approx(1.0)


def test_pooling_without_any_episode_is_nan():
    assert math.isnan(authors_normalized_reward(torch.zeros(6), torch.zeros(6, dtype=torch.long), 1.5))


# ----------------------------------------------------------------------------- the fixed-budget evaluation
def scripted(monkeypatch, poses, steps, episodes=2, max_steps=6, **kwargs):
    """An authors' evaluator on landmarks3 (2 agents, beta 2) whose every (partial) reset puts the agents at
    ``poses``; the policy holds the null action (the agents never move)."""
    ev = AuthorsEvaluator("landmarks3", 2, GoalSpace(3), episodes=episodes, steps=steps, max_steps=max_steps,
                          seed=0, **kwargs)
    pin_spawn(monkeypatch, ev.env, poses)
    return ev, FixedActions([[NULL, NULL]] * ev.env.batch_size[0])


@pytest.mark.parametrize("steps, per_world", [(36, 3), (40, 3), (34, 2), (10, 0)])
def test_a_policy_that_never_succeeds_counts_only_finished_episodes(monkeypatch, steps, per_world):
    """Nobody moves, nobody touches a landmark: every episode runs to the time limit 6 with group reward 0.
    2 worlds per goal, steps // 2 steps each: 18 steps -> episodes end at 6, 12, 18: 3 count (the last one ends
    exactly at the budget); 20 -> the 4th episode (steps 19-20) is dropped; 17 -> the 3rd is dropped; 5 -> none
    finished (NaN, not 0)."""
    ev, policy = scripted(monkeypatch, [FREE, FREE2], steps)
    out = ev.run(policy)
    assert out["eval/authors_episodes"] == 6 * 2 * per_world
    for name in GoalSpace(3).names:
        assert out[f"eval/goal/{name}/authors_episodes"] == 2 * per_world, name
    if per_world:
        assert out["eval/reward_normalized_authors"] == 0.0
    else:
        assert math.isnan(out["eval/reward_normalized_authors"])


def test_quickly_solved_goals_give_more_episodes(monkeypatch):
    """Agent 0 stands at landmark 0, agent 1 free, nobody moves, 2 worlds x 20 steps per goal, time limit 6.
    Goal 100 is achieved on step 1 of every episode (both agents get 0.5: group reward 1) and the world auto-resets:
    20 episodes per world, 40 for the goal. Every other goal fails (110 needs landmark 1 too): 3 finished episodes
    per world (the 4th is cut by the budget), 6 per goal, 30 in all.
    Pooled: 40 * 1 / 70 episodes / C (1.5) = 8/21. The coordinated evaluation of the same script (one episode per
    world) gives mean group 1/6 over mean best 1.5: 1/9."""
    ev, policy = scripted(monkeypatch, [A[0], FREE], steps=40)
    out = ev.run(policy)
    assert out["eval/goal/100/authors_episodes"] == 40
    assert [out[f"eval/goal/{n}/authors_episodes"] for n in ("010", "001", "110", "101", "011")] == [6] * 5
    assert out["eval/authors_episodes"] == 70
    assert out["eval/reward_normalized_authors"] == pytest.approx(8 / 21, abs=1e-6)
    coordinated = CoordinatedEvaluator("landmarks3", 2, GoalSpace(3), episodes=2, max_steps=6, seed=0)
    pin_spawn(monkeypatch, coordinated.env, [A[0], FREE])
    assert coordinated.run(policy)["eval/reward_normalized"] == pytest.approx(1 / 9, abs=1e-6)


def test_a_stochastic_policy_leaves_the_random_streams_alone_and_repeats():
    """A real (untrained) MLP actor, stochastic: the evaluation runs in a fork of torch's generator (its global
    state is unchanged, and building the evaluator draws nothing from it) and from its own seed (the same
    numbers at every call); deterministic actions give other episodes."""
    torch.manual_seed(1)
    before = torch.get_rng_state()
    ev = AuthorsEvaluator("landmarks3", 2, GoalSpace(3), episodes=2, steps=60, max_steps=10, seed=3)
    assert torch.equal(torch.get_rng_state(), before)
    obs_dim = ev.env.observation_spec[keys.OBSERVATION].shape[-1]
    actor = make_actor(obs_dim, 2, hidden=8, layers=1)
    before = torch.get_rng_state()
    first = ev.run(actor)
    assert torch.equal(torch.get_rng_state(), before)
    assert ev.run(actor) == first
    assert first["eval/authors_episodes"] >= 6 * 2 * 3  # every world finishes at least 30 // 10 episodes
    assert set(ev.run(actor, deterministic=True, prefix="x/")) == {k.replace("eval/", "x/") for k in first}


def test_a_recurrent_policy_starts_every_auto_reset_episode_from_zero(monkeypatch):
    """A GRU actor: on each step the worlds whose episode ended on the previous step (and all worlds on the first)
    carry is_init and a zero hidden state, the others their running state. The agents start in the middle, too far
    to reach a landmark: every episode runs to the time limit 4; 2 worlds x 10 steps per goal, resets after steps
    4 and 8 (2 counted episodes per world, the third dropped)."""
    ev = AuthorsEvaluator("landmarks3", 2, GoalSpace(3), episodes=2, steps=20, max_steps=4, seed=0,
                          recurrent_hidden=8)
    pin_spawn(monkeypatch, ev.env, [FREE, FREE2])
    obs_dim = ev.env.observation_spec[keys.OBSERVATION].shape[-1]
    actor = make_actor(obs_dim, 2, hidden=8, model="gru")
    hidden, B = (keys.AGENTS, "actor_hidden"), ev.env.batch_size[0]
    seen, ended = [], torch.ones(B, dtype=torch.bool)

    def policy(td):
        init, h = td.get("is_init").squeeze(-1), td.get(hidden)
        assert torch.equal(init, ended)
        assert (h[init] == 0).all() and (h[~init] != 0).any(-1).any(-1).all()
        seen.append(init.clone())
        return actor(td)

    step = ev.env.step_and_maybe_reset

    def step_and_record(td):
        nonlocal ended
        td, td_next = step(td)
        ended = td.get(("next", "done")).squeeze(-1).clone()
        return td, td_next

    monkeypatch.setattr(ev.env, "step_and_maybe_reset", step_and_record)
    out = ev.run(policy)
    assert len(seen) == 10 and sum(int(s.sum()) for s in seen) == B * (1 + 2)  # resets at steps 0, 4, 8
    assert out["eval/authors_episodes"] == 6 * 2 * 2


# ------------------------------------------------------------------------------- config and training side
def test_config_turns_it_off_and_sets_the_budget():
    gs = GoalSpace(3)
    assert authors_evaluator(TrainConfig(eval_authors=False), gs, False) is None
    ev = authors_evaluator(TrainConfig(eval_episodes=4, eval_authors_steps=1000), gs, False)
    assert ev.steps_per_world == 250 and ev.env.batch_size[0] == 6 * 4
    assert authors_evaluator(TrainConfig(eval_episodes=64), gs, False).steps_per_world == 5000 // 64


def test_training_measure_divides_the_mean_group_reward_by_the_constant():
    """Four transitions, three finished episodes (landmarks3, beta 2, C = 1.5): goal 100 with group reward 1,
    goal 110 with 2, goals (010, 001) with 0; an unfinished 110 episode does not count. train/reward = 1,
    train/reward_normalized_authors = 1 / 1.5; ours divides by the mean best of these goals, (1 + 2 + 1) / 3."""
    goal = torch.tensor([[0, 0], [3, 3], [3, 3], [1, 2]])
    reward = torch.tensor([[0.5, 0.5], [1.0, 1.0], [1.0, 1.0], [0.0, 0.0]]).unsqueeze(-1)
    done = torch.tensor([True, False, True, True]).unsqueeze(-1)
    agents = TensorDict({"goal_index": goal, "episode_reward": reward}, [4, 2])
    batch = TensorDict({"next": TensorDict({"done": done, "agents": agents}, [4])}, [4])
    out = training_measures(batch, GoalSpace(3))
    assert out["train/reward"] == pytest.approx(1.0)
    assert out["train/reward_normalized_authors"] == pytest.approx(2 / 3)
    assert out["train/reward_normalized"] == pytest.approx(0.75)
    none = training_measures(batch.apply(lambda x: torch.zeros_like(x) if x.dtype == torch.bool else x), GoalSpace(3))
    assert math.isnan(none["train/reward_normalized_authors"])


def test_a_run_logs_both_measures_and_its_training_is_unchanged():
    """A tiny run logs eval/reward_normalized_authors beside eval/reward_normalized at every evaluation, and every
    training measure equals that of the same run without the authors' evaluation."""
    from torchrl_decimsap.hydra_config import compose_config
    from torchrl_decimsap.training import train
    from torchrl_decimsap.training.logging import read_metrics

    tiny = ["env.num_envs=4", "env.max_steps=10", "algorithm.frames_per_batch=32", "algorithm.minibatch_size=16",
            "algorithm.epochs=1", "total_frames=64", "eval_every=1", "eval_episodes=1", "checkpoint_every=2",
            "model.hidden=8", "logger=none", "progress=false", "collector.workers=0", "coordinator=gcg"]
    rows = {}
    for on in (False, True):
        with tempfile.TemporaryDirectory() as d:
            train(compose_config(tiny + [f"eval_authors={on}", "eval_authors_steps=20", "eval_authors_every=1",
                                         f"run_dir={d}"]))
            rows[on] = read_metrics(d)
    for off, on in zip(rows[False], rows[True]):
        assert "eval/reward_normalized_authors" not in off and "eval/reward_normalized_authors" in on
        assert on["eval/authors_episodes"] >= 6 * 2  # 20 steps, time limit 10: at least 2 episodes per goal
        assert "train/reward_normalized_authors" in off
        for key, value in off.items():
            if key != "wall_time_s":
                assert on[key] == value or (value != value and on[key] != on[key]), key


def test_the_authors_evaluation_runs_at_every_kth_evaluation_and_at_the_end(tmp_path):
    """eval_authors_every=2 with eval_every=2 over 5 iterations: the coordinated evaluation at 2, 4 and 5 (the
    last), the authors' measure at its every 2nd evaluation (4) and at the last (5)."""
    from torchrl_decimsap.hydra_config import compose_config
    from torchrl_decimsap.training import train
    from torchrl_decimsap.training.logging import read_metrics

    tiny = ["env.num_envs=4", "env.max_steps=10", "algorithm.frames_per_batch=32", "algorithm.minibatch_size=16",
            "algorithm.epochs=1", "total_frames=160", "eval_every=2", "eval_episodes=1", "model.hidden=8",
            "logger=none", "progress=false", "collector.workers=0", "coordinator=independent",
            "eval_authors_steps=20", "eval_authors_every=2", f"run_dir={tmp_path}"]
    train(compose_config(tiny))
    rows = read_metrics(tmp_path)
    assert [r["iteration"] for r in rows if "eval/reward_normalized" in r] == [2, 4, 5]
    assert [r["iteration"] for r in rows if "eval/reward_normalized_authors" in r] == [4, 5]
