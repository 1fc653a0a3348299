"""Goal-pair values (do critics detect infeasible episodes?): the paper's classes of pairs, the same start states
for every pair, and which critics can see the partner's goal at all."""

import pytest
import torch

from torchrl_decimsap.goals import GoalSpace
from torchrl_decimsap.training.goal_pair_values import format_methods, goal_pair_values, main, pair_categories

TINY = ["env.num_envs=4", "env.max_steps=10", "algorithm.frames_per_batch=32", "algorithm.minibatch_size=16",
        "algorithm.epochs=1", "total_frames=64", "eval_every=2", "eval_episodes=1", "eval_authors=false",
        "model.hidden=8", "logger=none", "progress=false", "collector.workers=0"]


def test_pair_classes_by_hand():
    gs = GoalSpace(3)  # 100, 010, 001, 110, 101, 011
    cats = pair_categories(gs)
    assert cats[0] == ["individual"] * 6  # an individual goal: someone touching its landmark suffices
    assert cats[3] == ["overlapping_individual", "overlapping_individual", "disjoint_individual", "same",
                       "overlapping_cooperative", "overlapping_cooperative"]
    six = GoalSpace(6)
    a, b = six.names.index("110000"), six.names.index("001100")  # the paper's example of incompatible goals
    assert pair_categories(six)[a][b] == "disjoint_cooperative"
    assert pair_categories(six)[a][six.names.index("011000")] == "overlapping_cooperative"  # "partially aligned"


def test_fixed_starts_hold_through_the_goal_transforms_at_every_reset():
    """``set_spawn``: every reset of the transformed env starts each world where it was told (a reset's tensordict
    would lose the spawn entries in the transforms), until ``set_spawn()``; bad poses are refused at once."""
    from torchrl.envs import TransformedEnv

    from torchrl_decimsap.envs import LandmarksEnv
    from torchrl_decimsap.transforms import GoalConditioning

    base = LandmarksEnv("landmarks3", num_envs=4, n_agents=2, max_steps=5, seed=0)
    env = TransformedEnv(base, GoalConditioning(GoalSpace(3), goals=torch.tensor([[0, 3]] * 4)))
    positions, headings = base.world.sample_spawn(2, torch.Generator().manual_seed(7))
    base.set_spawn(positions.repeat(2, 1, 1), headings.repeat(2, 1))
    for _ in range(2):
        env.reset()
        assert torch.equal(base.world.positions, positions.repeat(2, 1, 1).to(base.world.positions.dtype))
    base.set_spawn()
    env.reset()
    assert not torch.equal(base.world.positions[:2], base.world.positions[2:])
    with pytest.raises(ValueError, match="headings"):
        base.set_spawn(positions.repeat(2, 1, 1))
    with pytest.raises(ValueError, match="shape"):
        base.set_spawn(positions, headings)


def _trained(tmp_path, coordinator, algorithm):
    from torchrl_decimsap.hydra_config import compose_config
    from torchrl_decimsap.training import train

    run_dir = tmp_path / f"{coordinator}_{algorithm}"
    torch.manual_seed(0)
    train(compose_config(TINY + [f"coordinator={coordinator}", f"algorithm={algorithm}", f"run_dir={run_dir}"]))
    return run_dir


@pytest.mark.parametrize("coordinator, algorithm, sees_partner", [
    ("independent", "ippo", False),  # its observation holds its own goal only: the control
    ("both_goals", "ippo", True),  # the partner's goal in the observation
    ("independent", "mappo", True),  # the partner's observation, goal included
    ("independent", "mappo_local", True),  # its own observation and action, and every goal
])
def test_only_critics_that_see_the_partners_goal_value_pairs_apart(tmp_path, coordinator, algorithm, sees_partner):
    """IPPO's critic with independent goals gets exactly one value per own goal whatever the partner's goal: that
    holds only if every pair is played from the same start states and each agent's table is indexed by its own
    goal (agent 1's transposed); every critic that reads the partner's goal tells the pairs apart."""
    out = goal_pair_values(_trained(tmp_path, coordinator, algorithm), starts=3)
    value, reward = torch.tensor(out["value"]), torch.tensor(out["reward"])
    assert value.shape == reward.shape == (2, 6, 6) and out["starts"] == 3
    spread = value.amax(-1) - value.amin(-1)  # [agent, own goal]: over the partner's goals
    if sees_partner:
        assert (spread > 1e-4).all(), spread
    else:  # equal up to float32 rounding of the mean over the starts
        assert spread.abs().max() < 1e-6 and out["partner_spread"] < 1e-6
        assert (value[:, 0] != value[:, 3]).all()  # but the own goal matters
    # own rewards are what a goal pays: 0, 1/beta = 0.5 or 1, averaged over the 3 starts
    assert ((reward * 6).round() == reward * 6).all() and reward.min() >= 0 and reward.max() <= 1
    assert (reward[:, :3] <= 0.5).all()  # an individual goal pays at most 1/beta
    assert set(out["by_category"]) <= {"individual", "same", "overlapping_cooperative", "overlapping_individual",
                                       "disjoint_individual"}
    assert sum(row["pairs"] for row in out["by_category"].values()) == 36
    row = format_methods([out, out]).splitlines()[-1]  # one row per method, means over its runs
    assert row.startswith(f"| {coordinator}, {algorithm} | 0, 0 | {out['partner_spread']:.3f} |")


def test_the_command_refuses_a_run_without_a_checkpoint_before_writing(tmp_path, capsys):
    (tmp_path / "run").mkdir()
    out = tmp_path / "values.json"
    with pytest.raises(SystemExit) as exit_:
        main([str(tmp_path / "run"), "--out", str(out)])
    assert exit_.value.code == 2 and "no checkpoint.pt" in capsys.readouterr().err and not out.exists()
