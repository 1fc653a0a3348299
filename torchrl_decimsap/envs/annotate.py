"""What a person needs to read an episode, drawn over a frame of :func:`~.render.render_world`.

- each agent's goal: one ring per landmark of its goal around the agent, in that landmark's colour (a
  cooperative goal of landmarks 0 and 1 on ``landmarks3``: a red and a blue ring);
- a gold disc at the agent's upper right once it has achieved its goal;
- a label under the agent: its slot, and with a population the member playing it (``s0 m3``), ``L`` for the
  leader;
- a caption strip under the room: the step, the leader and its message (gcg), and per slot its member, goal
  and whether it is achieved.

:func:`~.render.record_episode` annotates its frames with what the env's tensordict carries (goals from
:class:`~torchrl_decimsap.transforms.GoalConditioning`, members, leader and message from a coordinator or
:class:`~torchrl_decimsap.transforms.FixedMembers`); a raw env's frames stay plain.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .layouts import AGENT_RADIUS, Layout

ACHIEVED_COLOR = (255, 215, 0)
LABEL_COLOR = (255, 255, 255)
CAPTION_BACKGROUND = (0, 0, 0)
LINE_HEIGHT = 12


@dataclass
class EpisodeInfo:
    """What is known of one world's episode: per agent its goal's landmarks ``goal [N, L]`` (bool), the goal's
    name, the member playing the slot (``None`` without a population), whether it leads, and the message
    (-1: none)."""

    goal: np.ndarray
    goal_names: list[str]
    members: list[int] | None = None
    leader: list[bool] = field(default_factory=list)
    message: int = -1


def annotate(frame: np.ndarray, layout: Layout, positions, info: EpisodeInfo, step: int,
             achieved=None) -> np.ndarray:
    """``frame`` (``[size, size, 3]``) with rings, marks and labels over the agents at ``positions [N, 2]`` and a
    caption strip below; ``achieved [N]``: the agents whose goal is achieved."""
    size = frame.shape[0]
    scale = size / layout.room_size
    n = len(info.goal)
    achieved = np.zeros(n, dtype=bool) if achieved is None else np.asarray(achieved, dtype=bool).reshape(n)
    font = ImageFont.load_default()
    caption = _caption(info, step, achieved)
    image = Image.new("RGB", (size, size + LINE_HEIGHT * len(caption) + 4), CAPTION_BACKGROUND)
    image.paste(Image.fromarray(frame), (0, 0))
    draw = ImageDraw.Draw(image)
    r = AGENT_RADIUS * scale
    ring = max(1, round(1.5 * scale))
    for a, (x, y) in enumerate(np.asarray(positions, dtype=np.float64).reshape(n, 2) * scale):
        for k, landmark in enumerate(np.flatnonzero(info.goal[a])):
            rr = r + ring * (1.5 + 2 * k)
            draw.ellipse([x - rr, y - rr, x + rr, y + rr], outline=tuple(layout.landmarks[landmark].color), width=ring)
        if achieved[a]:
            d = max(3.0, r / 2.5)
            cx, cy = x + r * 0.8, y - r * 0.8
            draw.ellipse([cx - d, cy - d, cx + d, cy + d], fill=ACHIEVED_COLOR, outline=(0, 0, 0))
        draw.text((x - r, y + r + ring * (2 + 2 * int(info.goal[a].sum()))), _label(info, a), fill=LABEL_COLOR,
                  font=font)
    for i, line in enumerate(caption):
        draw.text((4, size + 2 + LINE_HEIGHT * i), line, fill=LABEL_COLOR, font=font)
    return np.asarray(image, dtype=np.uint8).copy()


def _label(info: EpisodeInfo, a: int) -> str:
    text = f"s{a}" + (f" m{info.members[a]}" if info.members is not None else "")
    return text + (" L" if info.leader and info.leader[a] else "")


def _caption(info: EpisodeInfo, step: int, achieved: np.ndarray) -> list[str]:
    lines = [f"step {step}"]
    if info.leader and any(info.leader):
        lead = info.leader.index(True)
        who = f"slot {lead}" + (f" (member {info.members[lead]})" if info.members is not None else "")
        lines[0] += f"   leader: {who}, message {info.message}"
    for a, name in enumerate(info.goal_names):
        member = f" = member {info.members[a]}" if info.members is not None else ""
        lines.append(f"slot {a}{member}: goal {name}" + ("  achieved" if achieved[a] else ""))
    return lines


__all__ = ["EpisodeInfo", "annotate"]
