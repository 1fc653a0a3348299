"""The Goal-coordination game's matrix update checked cell by cell against SPEC 4's rule, computed by hand:

    for each agent n and cell [g, m]: over the finished episodes in which n held goal g and the message was m,
    mean = (sum of n's own episode rewards) / (count);  C_n[g, m] <- (1 - alpha) C_n[g, m] + alpha * mean,
    and a cell without episodes reads mean = 0 (decays by (1 - alpha)), or keeps its value (keep_unvisited).

Goal order (landmarks3): 100, 010, 001, 110, 101, 011 (0..5).
"""

import pytest
import torch
from tensordict import TensorDict

from scripted import A, NULL, FixedActions, pin_spawn
from torchrl_decimsap import GoalCoordinator, GoalSpace, LandmarksEnv, goal_env
from torchrl_decimsap.coordination.game import GoalCoordinationGame

G, M = 6, 6


def one_update_game(n_agents=2, **kwargs):
    """A game whose ``update`` is exactly one application of the rule: schedule "batch" (the paper's written rule,
    one update per call; the other schedule, the authors', makes several per batch and is tested separately)."""
    return GoalCoordinationGame(GoalSpace(3), n_agents, messages=M, schedule="batch", **kwargs)


def episodes(goal, message, reward):
    """Finished episodes ``[E, N]`` as :func:`torchrl_decimsap.measures.finished_episodes` returns them."""
    goal, message = torch.as_tensor(goal), torch.as_tensor(message)
    reward = torch.as_tensor(reward, dtype=torch.float)
    return TensorDict({"goal_index": goal, "message": message, "is_leader": torch.zeros_like(goal, dtype=torch.bool),
                       "episode_reward": reward}, batch_size=goal.shape)


def start_matrices(n_agents=2):
    """A distinct value in every cell, so that a wrong cell or a missed decay shows: C_n[g, m] = 0.5 + n/10 +
    g/100 + m/1000 (e.g. C_0[3, 2] = 0.532, C_1[0, 5] = 0.605)."""
    n, g, m = torch.meshgrid(torch.arange(n_agents), torch.arange(G), torch.arange(M), indexing="ij")
    return 0.5 + n / 10 + g / 100 + m / 1000


# Five finished episodes (2 agents): (goals, message, own episode rewards)
#   e0: goals (110, 110), message 2, rewards (1, 1)      both achieved the cooperative goal
#   e1: goals (110, 100), message 2, rewards (0, 0.5)    the follower took an individual goal
#   e2: goals (100, 110), message 5, rewards (0.5, 0)
#   e3: goals (110, 110), message 2, rewards (0, 0)      failed
#   e4: goals (010, 010), message -1 (no message, not a game episode): must be ignored
BATCH = ([[3, 3], [3, 0], [0, 3], [3, 3], [1, 1]], [[2, 2], [2, 2], [5, 5], [2, 2], [-1, -1]],
         [[1, 1], [0, 0.5], [0.5, 0], [0, 0], [0.5, 0.5]])
# Cells with data and their means (hand): agent 0: [3, 2] <- e0, e1, e3: (1 + 0 + 0) / 3 = 1/3; [0, 5] <- e2: 0.5.
#                                          agent 1: [3, 2] <- e0, e3: (1 + 0) / 2 = 0.5; [0, 2] <- e1: 0.5;
#                                                   [3, 5] <- e2: 0 (visited, reward 0: decays like an empty cell,
#                                                   but is not kept by keep_unvisited).
VISITED = {(0, 3, 2): 1 / 3, (0, 0, 5): 0.5, (1, 3, 2): 0.5, (1, 0, 2): 0.5, (1, 3, 5): 0.0}


def expected_after(c, alpha, keep_unvisited, visited=VISITED):
    out = c.clone() if keep_unvisited else (1 - alpha) * c
    for (n, g, m), mean in visited.items():
        out[n, g, m] = (1 - alpha) * c[n, g, m] + alpha * mean
    return out


@pytest.mark.parametrize("keep_unvisited", [False, True])
def test_one_update_every_cell(keep_unvisited):
    """alpha = 0.25 from start_matrices: e.g. C_0[3, 2] = 0.75 * 0.532 + 0.25 / 3 = 0.48233,
    C_1[3, 5] = 0.75 * 0.635 = 0.47625 (both settings), an unvisited C_0[1, 1] = 0.75 * 0.511 = 0.38325 or 0.511
    kept; every one of the 72 cells is compared."""
    game = one_update_game(alpha=0.25, keep_unvisited=keep_unvisited)
    c = start_matrices()
    game.matrices.copy_(c)
    game.update(episodes(*BATCH))
    want = expected_after(c, 0.25, keep_unvisited)
    assert game.matrices[0, 3, 2].item() == pytest.approx(0.75 * 0.532 + 0.25 / 3)
    assert game.matrices[1, 3, 5].item() == pytest.approx(0.75 * 0.635)
    assert game.matrices[0, 1, 1].item() == pytest.approx(0.511 if keep_unvisited else 0.75 * 0.511)
    torch.testing.assert_close(game.matrices, want, rtol=0, atol=1e-6)


def test_the_update_follows_the_rewards():
    """The same goals and message, once with rewards (1, 1) and once with (0, 0), from zeros, alpha 0.1: cell
    [110, message 2] of both agents becomes 0.1 after the first and stays 0 after the second; with rewards
    (0.5, 1) agent 0's cell is 0.05 and agent 1's 0.1. A game that ignored the episode reward could not tell them
    apart."""
    def after(reward):
        game = one_update_game(alpha=0.1)
        game.update(episodes([[3, 3]], [[2, 2]], [reward]))
        return game.matrices

    win, loss, mixed = after([1, 1]), after([0, 0]), after([0.5, 1])
    assert win[:, 3, 2].tolist() == pytest.approx([0.1, 0.1])
    assert (loss == 0).all()
    assert mixed[:, 3, 2].tolist() == pytest.approx([0.05, 0.1])
    assert win.sum().item() == pytest.approx(0.2) and mixed.sum().item() == pytest.approx(0.15)


def test_updates_from_zeros_compose():
    """From the paper's start (zeros), alpha 0.1, three updates:
    1. e: goals (110, 110), message 2, rewards (1, 1)       -> C_n[3, 2] = 0.1 for both n, everything else 0
    2. e: goals (100, 100), message 4, rewards (0.5, 0.5)   -> C_n[3, 2] = 0.09, C_n[0, 4] = 0.05
       e: goals (110, 001), message 2, rewards (0, 0)          and agent 0's [3, 2] also got a 0: mean (0) -> 0.09;
                                                               agent 1's [2, 2] visited with 0 -> 0
    3. no episode at all                                    -> every cell x 0.9: 0.081, 0.045
    """
    game = one_update_game(alpha=0.1)
    game.update(episodes([[3, 3]], [[2, 2]], [[1, 1]]))
    want = torch.zeros(2, G, M)
    want[:, 3, 2] = 0.1
    torch.testing.assert_close(game.matrices, want)
    game.update(episodes([[0, 0], [3, 2]], [[4, 4], [2, 2]], [[0.5, 0.5], [0, 0]]))
    want[:, 3, 2], want[:, 0, 4] = 0.09, 0.05
    torch.testing.assert_close(game.matrices, want)
    game.update(episodes(torch.zeros(0, 2, dtype=torch.long), torch.zeros(0, 2, dtype=torch.long),
                         torch.zeros(0, 2)))
    want *= 0.9
    torch.testing.assert_close(game.matrices, want)


def test_three_agents_each_learn_from_their_own_reward():
    """3 agents, alpha 0.5, zeros: e0: goals (110, 110, 001), message 1, rewards (1, 1, 0);
    e1: goals (110, 100, 001), message 1, rewards (1, 0.5, 0).  Agent 0: [3, 1] mean 1 -> 0.5.
    Agent 1: [3, 1] mean 1 -> 0.5 and [0, 1] mean 0.5 -> 0.25.  Agent 2: [2, 1] mean 0 -> 0. Nothing else moves."""
    game = one_update_game(3, alpha=0.5)
    game.update(episodes([[3, 3, 2], [3, 0, 2]], [[1, 1, 1], [1, 1, 1]], [[1, 1, 0], [1, 0.5, 0]]))
    want = torch.zeros(3, G, M)
    want[0, 3, 1], want[1, 3, 1], want[1, 0, 1] = 0.5, 0.5, 0.25
    torch.testing.assert_close(game.matrices, want)


# ------------------------------------------------------------------ through the GoalCoordinator (a batch)
def batch_of(goal, message, reward, done):
    """A collected batch ``[B, T]`` as the collector gives it: per step ``("next", "done")`` and the agents'
    goal, message, role and accumulated ``episode_reward`` ``[B, T, N(, 1)]``."""
    goal, message = torch.tensor(goal), torch.tensor(message)
    reward, done = torch.tensor(reward, dtype=torch.float), torch.tensor(done)
    B, T, N = goal.shape
    agents = TensorDict({"goal_index": goal, "message": message, "is_leader": torch.zeros_like(goal, dtype=torch.bool),
                         "episode_reward": reward.unsqueeze(-1)}, batch_size=[B, T, N])
    nxt = TensorDict({"done": done.unsqueeze(-1), "agents": agents}, batch_size=[B, T])
    return TensorDict({"next": nxt}, batch_size=[B, T])


def hand_batch():
    """2 worlds x 4 steps (0-based).
    World 0: episode (goals 110, 110; message 2) ends at step 1 with rewards (1, 1); the next one (110, 100;
    message 2) has collected (0, 0.5) by step 3 but has not finished: it must not count.
    World 1: episode (100, 110; message 5) collects (0.5, 0) at step 1 and ends at step 2 with (0.5, 0); the next
    one (110, 110; message 2) starts at step 3, unfinished. Finished episodes: 2."""
    g = [[[3, 3], [3, 3], [3, 0], [3, 0]], [[0, 3], [0, 3], [0, 3], [3, 3]]]
    m = [[[2, 2], [2, 2], [2, 2], [2, 2]], [[5, 5], [5, 5], [5, 5], [2, 2]]]
    r = [[[0, 0], [1, 1], [0, 0.5], [0, 0.5]], [[0, 0], [0.5, 0], [0.5, 0], [0, 0]]]
    done = [[False, True, False, False], [False, False, True, False]]
    return batch_of(g, m, r, done)


# Finished: (goals 110, 110; msg 2; rewards 1, 1) and (100, 110; msg 5; 0.5, 0). alpha 0.2 from start_matrices:
#   agent 0: [3, 2] mean 1, [0, 5] mean 0.5; agent 1: [3, 2] mean 1, [3, 5] mean 0.
BATCH_VISITED = {(0, 3, 2): 1.0, (0, 0, 5): 0.5, (1, 3, 2): 1.0, (1, 3, 5): 0.0}


def coordinator(schedule):
    coord = GoalCoordinator.make("gcg", GoalSpace(3), n_agents=2, num_envs=2, messages=M, alpha=0.2,
                                 schedule=schedule)
    coord.strategy.matrices.copy_(start_matrices())
    return coord


def test_coordinator_update_learns_from_the_finished_episodes_of_a_batch():
    """schedule=batch: one update from the two finished episodes (hand: BATCH_VISITED), every cell compared;
    the unfinished episodes' partial rewards do not count."""
    coord = coordinator("batch")
    coord.update(hand_batch())
    torch.testing.assert_close(coord.strategy.matrices, expected_after(start_matrices(), 0.2, False, BATCH_VISITED),
                               rtol=0, atol=1e-6)


@pytest.mark.parametrize("groups,epochs", [(1, 2), (2, 1)])
def test_split_schedule_makes_epochs_times_groups_updates(groups, epochs):
    """schedule=split: epochs x groups updates per call, each over one random group of the episodes. Two identical
    episodes (goals 110, 110; message 2; rewards 1, 0.5), so that every group sees the same data whatever the
    draw: (groups 1, epochs 2) and (groups 2, epochs 1) both apply the rule twice. alpha 0.2, from C0:
        visited:   C2 = 0.8 (0.8 C0 + 0.2 m) + 0.2 m = 0.64 C0 + 0.36 m, m = 1 (agent 0), 0.5 (agent 1)
        unvisited: C2 = 0.64 C0"""
    game = GoalCoordinationGame(GoalSpace(3), 2, messages=M, alpha=0.2, schedule="split", groups=groups,
                                epochs=epochs)
    game.matrices.copy_(start_matrices())
    game.update(episodes([[3, 3], [3, 3]], [[2, 2], [2, 2]], [[1, 0.5], [1, 0.5]]), torch.Generator().manual_seed(0))
    want = 0.64 * start_matrices()
    want[0, 3, 2] += 0.36 * 1.0
    want[1, 3, 2] += 0.36 * 0.5
    torch.testing.assert_close(game.matrices, want, rtol=0, atol=1e-6)


# ------------------------------------------------------------- the env's own rewards reach the game
def test_the_game_learns_the_rewards_the_env_pays(monkeypatch):
    """Real episodes: 16 landmarks3 worlds, time limit 1, agents placed at every reset touching landmark 0 (agent 0)
    and landmark 1 (agent 1), null actions. Every episode ends at step 1 and an agent's own reward is fixed by its
    own goal: 100 -> 0.5, 010 -> 0.5, 001 -> 0, 110 -> 1, 101 -> 0, 011 -> 0 (beta 2). Goals and messages come from
    the game (all-zero matrices: uniform). After 3 steps (48 episodes) one update from zeros with alpha 0.1 must
    give, for every agent n and cell [g, m]: 0.1 * reward(g) if n held g under message m in some episode, else 0."""
    env = goal_env(LandmarksEnv("landmarks3", num_envs=16, max_steps=1, seed=0), "gcg", seed=0, messages=M,
                   alpha=0.1, schedule="batch")
    pin_spawn(monkeypatch, env, [A[0], A[1]])
    coord = env.transform[0]
    batch = env.rollout(3, FixedActions([[NULL, NULL]] * 16), break_when_any_done=False)
    assert batch["next", "done"].all()
    pays = torch.tensor([0.5, 0.5, 0.0, 1.0, 0.0, 0.0])
    goal = batch["next", "agents", "goal_index"].reshape(-1, 2)
    message = batch["next", "agents", "message"].reshape(-1, 2)
    torch.testing.assert_close(batch["next", "agents", "episode_reward"].reshape(-1, 2), pays[goal])
    want = torch.zeros(2, G, M)
    for e in range(goal.shape[0]):
        for n in range(2):
            want[n, goal[e, n], message[e, n]] = 0.1 * pays[goal[e, n]]
    assert (want > 0).sum() >= 10  # enough rewarded cells to see a wrong reward
    coord.update(batch)
    torch.testing.assert_close(coord.strategy.matrices, want, rtol=0, atol=1e-6)
