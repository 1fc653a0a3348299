import math

import numpy as np
import pytest
import torch
from PIL import Image

from torchrl_decimsap.envs.landmarks import LandmarksEnv
from torchrl_decimsap.envs.layouts import get_layout
from torchrl_decimsap.envs.render import (
    AGENT_PALETTE,
    FLOOR_COLOR,
    FrameWindow,
    record_episode,
    render_env,
    render_world,
    write_gif,
)

POSITIONS = [[100.0, 200.0], [300.0, 200.0]]


def pixel(frame: np.ndarray, x: float, y: float, size: int = 400, room: float = 400.0) -> tuple[int, ...]:
    s = size / room
    return tuple(int(v) for v in frame[int(y * s), int(x * s)])


@pytest.mark.parametrize("name", ["landmarks3", "landmarks6"])
@pytest.mark.parametrize("size", [400, 200])
def test_landmarks_and_agents(name, size):
    layout = get_layout(name)
    frame = render_world(layout, torch.tensor(POSITIONS), torch.tensor([0.0, 1.0]), size=size)
    assert frame.shape == (size, size, 3) and frame.dtype == np.uint8
    for lm in layout.landmarks:
        assert pixel(frame, *lm.center, size=size) == lm.color
    for n, (x, y) in enumerate(POSITIONS):
        assert pixel(frame, x, y, size=size) == AGENT_PALETTE[n]
    assert pixel(frame, 200, 300, size=size) == FLOOR_COLOR


@pytest.mark.parametrize("inputs", ["numpy", "list"])
def test_agent_centre_colour_and_input_types(inputs):
    layout = get_layout("landmarks3")
    pos, head = np.array(POSITIONS), np.array([math.pi, math.pi])
    if inputs == "list":
        pos, head = pos.tolist(), head.tolist()
    frame = render_world(layout, pos, head)
    for n, (x, y) in enumerate(POSITIONS):
        assert pixel(frame, x, y) == AGENT_PALETTE[n]
        assert pixel(frame, x + 8, y) == AGENT_PALETTE[n]
        assert pixel(frame, x - 12, y) == (0, 0, 0)


def test_many_agents_cycle_the_palette():
    layout = get_layout("landmarks3")
    n = len(AGENT_PALETTE) + 1
    pos = [[60.0 + 36 * k, 200.0] for k in range(n)]
    frame = render_world(layout, pos, [-math.pi / 2] * n)
    for k in range(n):
        assert pixel(frame, *pos[k]) == AGENT_PALETTE[k % len(AGENT_PALETTE)]


@pytest.mark.parametrize("heading, dx, dy", [(0.0, 12, 0), (math.pi / 2, 0, 12)])
def test_heading_line(heading, dx, dy):
    layout = get_layout("landmarks3")
    x, y = 200.0, 200.0
    frame = render_world(layout, [[x, y]], [heading])
    assert pixel(frame, x, y) == AGENT_PALETTE[0]
    assert pixel(frame, x + dx, y + dy) == (0, 0, 0)
    assert pixel(frame, x - dx, y - dy) == AGENT_PALETTE[0]  # the other side is not drawn
    if heading == math.pi / 2:  # pointing to larger y: the line is in the rows below the centre
        col = frame[:, int(x), :]
        black_rows = np.flatnonzero((col == 0).all(-1))
        assert black_rows.min() >= int(y) - 2 and black_rows.max() > int(y) + 10


def test_walls_and_touch_outline():
    layout = get_layout("landmarks3")
    frame = render_world(layout, [[200.0, 200.0]], [0.0], touches=[[False, True, False]])
    wall = pixel(frame, 100, 1)  # top wall, left of the blue landmark
    assert wall not in (FLOOR_COLOR, (0, 0, 0)) and wall == pixel(frame, 200, 398) == pixel(frame, 1, 200)
    assert pixel(frame, 200, 200 - 16 + 0.5) == (255, 255, 255)  # the outline on the rim
    plain = render_world(layout, [[200.0, 200.0]], [0.0])
    assert pixel(plain, 200, 200 - 16 + 0.5) != (255, 255, 255)


def test_render_env_matches_world():
    env = LandmarksEnv("landmarks3", num_envs=2, seed=0)
    env.place(torch.tensor([POSITIONS, [[150.0, 150.0], [250.0, 250.0]]]), headings=[[0.0, 1.0], [2.0, 3.0]])
    frame = render_env(env, index=1, size=200)
    assert frame.shape == (200, 200, 3)
    assert np.array_equal(frame, render_world(env.layout, [[150.0, 150.0], [250.0, 250.0]], [2.0, 3.0], 200))


def test_write_gif(tmp_path):
    frames = [np.full((32, 48, 3), 40 * k, dtype=np.uint8) for k in range(4)]
    path = write_gif(frames, tmp_path / "sub" / "dir" / "x.gif", fps=10)
    assert path.exists()
    with Image.open(path) as im:
        assert im.n_frames == 4 and im.size == (48, 32)
    with pytest.raises(ValueError, match="frame"):
        write_gif([], tmp_path / "empty.gif")


def test_record_episode(tmp_path):
    env = LandmarksEnv("landmarks3", num_envs=2, max_steps=5, seed=0)
    path = record_episode(env, path=tmp_path / "ep.gif", size=100, fps=20)
    assert path == tmp_path / "ep.gif"
    with Image.open(path) as im:
        # Pillow merges identical consecutive frames (an agent that did not move a pixel) into one longer
        # frame, so count time, not frames: reset + 5 steps at 50 ms each
        total = 0
        for i in range(im.n_frames):
            im.seek(i)
            total += im.info["duration"]
        assert total == 6 * 50 and im.size == (100, 100)


def test_record_episode_with_policy_and_max_steps(tmp_path):
    env = LandmarksEnv("landmarks3", num_envs=2, max_steps=5, seed=0)
    calls = []

    def forward(td):
        calls.append(1)
        td.set(("agents", "action"), torch.full((2, 2), 7, dtype=torch.long))  # push forward
        return td

    path = record_episode(env, policy=forward, path=tmp_path / "p.gif", max_steps=3, index=1, size=64)
    with Image.open(path) as im:
        assert im.n_frames == 4
    assert len(calls) == 3



def test_frame_window_is_unavailable_without_a_display(agg):
    assert FrameWindow.available() is False


def test_frame_window_shows_frames_and_closes(agg):
    import warnings

    frames = [np.full((20, 30, 3), v, dtype=np.uint8) for v in (0, 100, 200)]
    before = set(agg.get_fignums())
    window = FrameWindow("test", fps=1000)
    assert not window.is_open
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Agg: "FigureCanvasAgg is non-interactive, and thus cannot be shown"
        for frame in frames:
            window.show(frame)
            assert window.is_open and np.array_equal(window._image.get_array(), frame)
        assert len(set(agg.get_fignums()) - before) == 1  # one figure, reused
        assert window._figure.get_size_inches() * window._figure.dpi == pytest.approx([30, 20])
        window.close()
        assert not window.is_open and set(agg.get_fignums()) == before
        window.show(frames[0])  # opens again after a close (or after the user closed the window)
        assert window.is_open
        window.close()
        window.close()  # twice is fine
