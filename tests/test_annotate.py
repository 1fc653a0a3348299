"""Annotated episode frames (issue 13): goal rings in the goal's landmark colours, the achieved mark, labels and
the caption; ``record_episode`` annotates goal stacks only; ``record_run`` records a trained population's pair."""

import numpy as np
import pytest
import torch
from PIL import Image
from torchrl.envs import TransformedEnv

from torchrl_decimsap.envs import LandmarksEnv
from torchrl_decimsap.envs.annotate import ACHIEVED_COLOR, LINE_HEIGHT, EpisodeInfo, annotate
from torchrl_decimsap.envs.layouts import AGENT_RADIUS, get_layout
from torchrl_decimsap.envs.render import record_episode, render_world
from torchrl_decimsap.transforms import FixedMembers, GoalConditioning

LAYOUT = get_layout("landmarks3")
POS = [[200.0, 200.0], [100.0, 150.0]]


def frame(goal, achieved=None, members=None, leader=None):
    plain = render_world(LAYOUT, POS, [0.0, 0.0], size=400)
    info = EpisodeInfo(np.array(goal, dtype=bool), ["".join("1" if b else "0" for b in g) for g in goal], members,
                       leader or [], 7 if leader else -1)
    return plain, annotate(plain, LAYOUT, POS, info, step=3, achieved=achieved)


def ring_colours(image, x, y, radius):
    """The colours on a circle of ``radius`` px around (x, y)."""
    angles = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    return {tuple(image[int(round(y + radius * np.sin(a))), int(round(x + radius * np.cos(a)))]) for a in angles}


def test_each_goal_landmark_gets_a_ring_in_its_colour_and_the_room_is_kept():
    plain, image = frame([[1, 1, 0], [0, 0, 1]])
    changed = np.argwhere((image[:400] != plain).any(-1))  # [row, col] of every pixel the annotation changed
    near = [np.hypot(changed[:, 1] - x, changed[:, 0] - y) < 45 for x, y in POS]
    assert len(changed) and (near[0] | near[1]).all() and image.shape[0] > 400  # only around the agents
    red, blue, white = (tuple(lm.color) for lm in LAYOUT.landmarks)
    r = AGENT_RADIUS  # size 400 = room size: 1 px per unit; rings at r + 1.5 * 1.5, r + 1.5 * 3.5 (width 2)
    assert red in ring_colours(image, 200, 200, r + 2.5) and blue in ring_colours(image, 200, 200, r + 5.5)
    assert white in ring_colours(image, 100, 150, r + 2.5) and red not in ring_colours(image, 100, 150, r + 2.5)
    assert red not in ring_colours(plain, 200, 200, r + 2.5)  # not there before


def test_the_achieved_mark_the_labels_and_the_caption():
    _, none = frame([[1, 0, 0], [1, 0, 0]], achieved=[False, False])
    _, first = frame([[1, 0, 0], [1, 0, 0]], achieved=[True, False], members=[3, 5], leader=[True, False])
    gold = lambda im, x, y: (np.abs(im[y - 25:y, x:x + 25].astype(int) - ACHIEVED_COLOR).sum(-1) == 0).any()  # noqa
    assert gold(first, 200, 200) and not gold(first, 100, 150) and not gold(none, 200, 200)
    assert first.shape[0] == 400 + 3 * LINE_HEIGHT + 4  # step + leader, and one line per slot
    assert not np.array_equal(first[400:], none[400:])  # the caption says more (members, leader, achieved)


def test_record_episode_annotates_a_goal_stack_and_shows_members(tmp_path):
    base = LandmarksEnv("landmarks3", num_envs=2, max_steps=4, seed=0)
    env = TransformedEnv(base, GoalConditioning(goals=["110", "110"]))
    env.append_transform(FixedMembers(torch.tensor([[2, 0], [1, 3]]), 4))
    path = record_episode(env, path=tmp_path / "ep.gif", size=200)
    with Image.open(path) as im:
        assert im.size == (200, 200 + 3 * LINE_HEIGHT + 4)
    raw = record_episode(base, path=tmp_path / "raw.gif", size=200)
    with Image.open(raw) as im:
        assert im.size == (200, 200)  # a raw env's frames stay plain


def test_record_run_plays_a_trained_populations_pair(tmp_path):
    from torchrl_decimsap.hydra_config import compose_config
    from torchrl_decimsap.training import train
    from torchrl_decimsap.training.record import record_run

    train(compose_config(["env.num_envs=4", "env.max_steps=6", "algorithm.frames_per_batch=32",
                          "algorithm.minibatch_size=16", "algorithm.epochs=1", "total_frames=32", "eval_episodes=1",
                          "eval_authors_steps=6", "model.hidden=8", "logger=none", "progress=false",
                          "collector.workers=0", "population=4", f"run_dir={tmp_path}"]))
    for goal in (None, "011"):
        path = record_run(tmp_path, tmp_path / f"{goal}.gif", goal=goal, members=[3, 1], size=160)
        with Image.open(path) as im:
            assert im.n_frames >= 2 and im.size == (160, 160 + 3 * LINE_HEIGHT + 4)
    with pytest.raises(ValueError, match="distinct"):
        record_run(tmp_path, tmp_path / "x.gif", members=[1, 1])
