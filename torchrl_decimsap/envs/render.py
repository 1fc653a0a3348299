"""Top-down pictures and GIFs of the Cooperative Landmarks world (SPEC.md section 2), with numpy and Pillow.

Coordinates are pymunk's: x to the right, y grows downward, which is also the image's row order, so nothing is
flipped; a heading ``h`` (radians) points along ``(cos h, sin h)``. Room units are scaled by
``size / layout.room_size``.

Colours: the floor is dark grey, the four walls (boxes 10 thick centred on the room border) mid grey, and each
landmark is filled with its layout colour (SPEC.md section 2, see :mod:`.layouts`): ``landmarks3`` has red
(255, 0, 0), blue (0, 0, 255) and white; ``landmarks6`` red, green (0, 255, 0), white, cyan (0, 255, 255), blue
and purple (150, 0, 200). Agents are circles of radius 16 filled from :data:`AGENT_PALETTE` (agent ``n`` gets
colour ``n % len(AGENT_PALETTE)``) with a black line along the heading from the centre (starting a quarter
radius out, so that the centre pixel keeps the agent's colour) to the rim; an agent that touches a landmark gets a
thin white outline.

:class:`FrameWindow` shows frames one after another in a matplotlib window (the PettingZoo env's
``render_mode="human"``); it needs a display and an interactive matplotlib backend, see
:meth:`FrameWindow.available`.
"""

from __future__ import annotations

import math
import pathlib
from typing import Any, Callable, Sequence

import numpy as np
from PIL import Image, ImageDraw

from .annotate import EpisodeInfo, annotate
from .layouts import AGENT_RADIUS, Layout

FLOOR_COLOR = (40, 40, 40)
WALL_COLOR = (128, 128, 128)
HEADING_COLOR = (0, 0, 0)
TOUCH_COLOR = (255, 255, 255)
AGENT_PALETTE: tuple[tuple[int, int, int], ...] = (
    (255, 140, 0),  # orange
    (255, 230, 0),  # yellow
    (255, 0, 255),  # magenta
    (160, 255, 60),  # lime
    (255, 120, 160),  # pink
    (0, 150, 136),  # teal
    (140, 90, 40),  # brown
    (120, 120, 255),  # periwinkle
)


def _as_numpy(x: Any) -> np.ndarray:
    if hasattr(x, "detach"):  # a torch tensor
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float64)


def render_world(
    layout: Layout, positions: Any, headings: Any, size: int = 400, touches: Any = None
) -> np.ndarray:
    """RGB uint8 image ``[size, size, 3]`` of one world.

    Args:
        layout: the world's :class:`~.layouts.Layout` (walls, landmarks and their colours, room size).
        positions: agent centres ``[N, 2]`` in room units (torch tensor, numpy array or nested list).
        headings: agent headings ``[N]`` in radians (``[N, 1]`` is accepted too).
        size: side of the square image in pixels.
        touches: optional ``[N, L]`` bool; agents touching any landmark get a thin white outline.
    """
    pos = _as_numpy(positions).reshape(-1, 2)
    head = _as_numpy(headings).reshape(-1)
    if head.shape[0] != pos.shape[0]:
        raise ValueError(f"got {pos.shape[0]} positions but {head.shape[0]} headings")
    touching = np.zeros(len(pos), dtype=bool)
    if touches is not None:
        touching = _as_numpy(touches).reshape(len(pos), -1).astype(bool).any(-1)
    scale = size / layout.room_size
    image = Image.new("RGB", (size, size), FLOOR_COLOR)
    draw = ImageDraw.Draw(image)

    def box(bounds: Sequence[float], color: tuple[int, int, int]) -> None:
        x0, y0, x1, y1 = (round(v * scale) for v in bounds)
        if x1 > x0 and y1 > y0:  # Pillow includes the far edge: a box [x0, x1) covers pixels x0 .. x1 - 1
            draw.rectangle([x0, y0, x1 - 1, y1 - 1], fill=tuple(color))

    for wall in layout.walls:
        box(wall, WALL_COLOR)
    for landmark in layout.landmarks:
        box(landmark.bounds, landmark.color)
    r = AGENT_RADIUS * scale
    line_width = max(2, round(2 * scale))
    for n, ((x, y), h, touch) in enumerate(zip(pos * scale, head, touching)):
        outline, width = (TOUCH_COLOR, max(1, round(scale))) if touch else (None, 0)
        draw.ellipse([x - r, y - r, x + r, y + r], fill=AGENT_PALETTE[n % len(AGENT_PALETTE)],
                     outline=outline, width=width)
        dx, dy = r * math.cos(h), r * math.sin(h)  # starts a quarter radius out: the centre keeps the fill
        draw.line([(x + dx / 4, y + dy / 4), (x + dx, y + dy)], fill=HEADING_COLOR, width=line_width)
    return np.asarray(image, dtype=np.uint8).copy()


def render_env(env: Any, index: int = 0, size: int = 400, touches: Any = None) -> np.ndarray:
    """:func:`render_world` of world ``index`` of a :class:`~.landmarks.LandmarksEnv` (its current state)."""
    return render_world(env.layout, env.world.positions[index], env.world.headings[index], size, touches)


def write_gif(frames: Sequence[np.ndarray], path: str | pathlib.Path, fps: float = 20) -> pathlib.Path:
    """Write RGB uint8 ``frames`` (each ``[H, W, 3]``) as a looping animated GIF at ``fps``; returns the path."""
    if len(frames) == 0:
        raise ValueError("write_gif needs at least one frame, got an empty list")
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:],
                   duration=max(1, round(1000 / fps)), loop=0)
    return path


def record_episode(
    env: Any,
    policy: Callable[[Any], Any] | None = None,
    path: str | pathlib.Path = "episode.gif",
    max_steps: int | None = None,
    index: int = 0,
    size: int = 400,
    fps: float = 20,
) -> pathlib.Path:
    """Reset ``env`` and play one episode of world ``index`` into a GIF at ``path``; returns the path.

    ``env`` is a TorchRL env whose base env is a :class:`~.landmarks.LandmarksEnv` (a ``TransformedEnv`` is
    fine). Actions come from ``policy(td)`` when given, else from ``env.rand_action(td)``. One frame is drawn
    after the reset and one after each step, until world ``index`` is done or after ``max_steps`` steps
    (default: the base env's ``max_steps``). Agents touching a landmark on a step are outlined in white. When the
    env carries goals (a goal stack), every frame is annotated (:mod:`.annotate`: goal rings, achieved marks,
    slots, members, the leader and its message, the step); :func:`~torchrl_decimsap.training.record.record_run`
    records a trained run's checkpoint.
    """
    from torchrl.envs.utils import step_mdp

    base = getattr(env, "base_env", env)
    max_steps = base.max_steps if max_steps is None else int(max_steps)
    td = env.reset()
    info = _episode_info(td, base, index)

    def frame(step, touches=None, achieved=None):
        image = render_env(base, index, size, touches)
        if info is None:
            return image
        return annotate(image, base.layout, base.world.positions[index].cpu(), info, step, achieved)

    frames = [frame(0)]
    for t in range(max_steps):
        td = policy(td) if policy is not None else env.rand_action(td)
        td = env.step(td)
        nxt = td.get("next")
        achieved = nxt.get(("agents", "terminated"), None)
        frames.append(frame(t + 1, nxt.get(("agents", "touches"))[index],
                            None if achieved is None else achieved[index].cpu().numpy()))
        if bool(nxt.get("done")[index].any()):
            break
        td = step_mdp(td)
    return write_gif(frames, path, fps)


def _episode_info(td, base, index: int):
    """The episode's goals, members, leader and message in world ``index`` of a reset tensordict, or ``None``
    when it carries no goals."""
    goal = td.get(("agents", "goal"), None)
    if goal is None:
        return None
    hot = goal[index].cpu().numpy() > 0
    names = ["".join("1" if b else "0" for b in row) for row in hot]
    member = td.get(("agents", "member"), None)
    leader = td.get(("agents", "is_leader"), None)
    message = td.get(("agents", "message"), None)
    return EpisodeInfo(hot, names, None if member is None else member[index].tolist(),
                       [] if leader is None else leader[index].tolist(),
                       -1 if message is None else int(message[index, 0]))


class FrameWindow:
    """A matplotlib window that shows RGB frames one after another, at most ``fps`` of them a second.

    Meant for a machine with a display: check :meth:`available` first (without a display matplotlib falls back
    to its non-interactive Agg backend, where nothing can be shown). pyplot is imported only when a window is
    first used. :meth:`show` opens the window on its first call (and again if it was closed), draws the frame
    and lets the GUI run for ``1 / fps`` seconds; :meth:`close` closes it.
    """

    def __init__(self, title: str = "Cooperative Landmarks", fps: float = 20):
        self.title = title
        self.fps = float(fps)
        self._figure = None
        self._image = None

    @staticmethod
    def available() -> bool:
        """Whether matplotlib's backend can open windows here (an interactive one, e.g. TkAgg or QtAgg).

        Importing pyplot settles the backend: without a display that is ``agg``, and this is False. Browser-based
        (``webagg``) and notebook-inline backends count as unavailable: a notebook should use ``rgb_array``.
        """
        import matplotlib
        import matplotlib.pyplot  # noqa: F401  (settles the backend)

        backend = matplotlib.get_backend().lower()
        try:
            from matplotlib.backends import BackendFilter, backend_registry

            interactive = set(backend_registry.list_builtin(BackendFilter.INTERACTIVE))
        except ImportError:  # matplotlib < 3.9
            from matplotlib.rcsetup import interactive_bk

            interactive = {b.lower() for b in interactive_bk}
        return backend in interactive - {"webagg"}

    @property
    def is_open(self) -> bool:
        import matplotlib.pyplot as plt

        return self._figure is not None and plt.fignum_exists(self._figure.number)

    def show(self, frame: np.ndarray) -> None:
        """Draw ``frame`` (``[H, W, 3]`` uint8) in the window, opening it if needed."""
        import matplotlib.pyplot as plt

        frame = np.asarray(frame, dtype=np.uint8)
        if not self.is_open:
            height, width = frame.shape[:2]
            self._figure = plt.figure(self.title, figsize=(width / 100, height / 100), dpi=100)
            axes = self._figure.add_axes((0, 0, 1, 1))
            axes.set_axis_off()
            self._image = axes.imshow(frame, interpolation="nearest")
            plt.show(block=False)
        else:
            self._image.set_data(frame)
        self._figure.canvas.draw_idle()
        self._figure.canvas.flush_events()
        self._figure.canvas.start_event_loop(1.0 / self.fps)

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
        self._figure = self._image = None
