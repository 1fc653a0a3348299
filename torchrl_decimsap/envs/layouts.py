"""Layouts of the Cooperative Landmarks world (SPEC.md section 2).

A layout is a list of axis-aligned boxes (the landmarks) inside a square room, plus the episode time limit.
``landmarks3`` and ``landmarks6`` are the paper's two worlds; new ones are made with :class:`Layout` directly
or registered under a name with :func:`register_layout`::

    from torchrl_decimsap.envs import Layout, Landmark, register_layout
    register_layout(Layout("corners4", landmarks=(
        Landmark((30, 30), (40, 40), (255, 0, 0)), Landmark((370, 30), (40, 40), (0, 255, 0)),
        Landmark((30, 370), (40, 40), (0, 0, 255)), Landmark((370, 370), (40, 40), (255, 255, 255)),
    ), max_steps=300))
"""

from __future__ import annotations

from dataclasses import dataclass, field

ROOM_SIZE = 400.0
WALL_THICKNESS = 10.0
AGENT_RADIUS = 16.0
AGENT_MASS = 10.0
ELASTICITY = 0.5
FRICTION = 0.8
TOUCH_MARGIN = 2.5
"""An agent touches a landmark when the gap between its circle and the box is at most this (px)."""
SPAWN_RANGE = (50.0, 350.0)


@dataclass(frozen=True)
class Landmark:
    """A solid static box: centre (x, y), size (x-extent, y-extent), RGB colour."""

    center: tuple[float, float]
    size: tuple[float, float]
    color: tuple[int, int, int] = (255, 255, 255)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax)."""
        (cx, cy), (w, h) = self.center, self.size
        return (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)


@dataclass(frozen=True)
class Layout:
    """A room with landmarks. ``max_steps`` is the episode time limit."""

    name: str
    landmarks: tuple[Landmark, ...]
    max_steps: int = 250
    room_size: float = field(default=ROOM_SIZE)

    def __post_init__(self):
        object.__setattr__(self, "landmarks", tuple(self.landmarks))
        if len(self.landmarks) < 1:
            raise ValueError(f"layout {self.name!r} has no landmarks; a layout needs at least one")
        if self.max_steps < 1:
            raise ValueError(f"layout {self.name!r}: max_steps must be >= 1, got {self.max_steps}")
        for k, lm in enumerate(self.landmarks):
            if lm.size[0] <= 0 or lm.size[1] <= 0:
                raise ValueError(f"layout {self.name!r}: landmark {k} has size {lm.size}; sizes must be > 0")
            x0, y0, x1, y1 = lm.bounds
            if x1 < 0 or y1 < 0 or x0 > self.room_size or y0 > self.room_size:
                raise ValueError(
                    f"layout {self.name!r}: landmark {k} with bounds {lm.bounds} lies outside the room "
                    f"[0, {self.room_size}]^2"
                )
        for i, a in enumerate(self.landmarks):
            for j in range(i + 1, len(self.landmarks)):
                b = self.landmarks[j]
                ax0, ay0, ax1, ay1 = a.bounds
                bx0, by0, bx1, by1 = b.bounds
                if ax0 < bx1 and bx0 < ax1 and ay0 < by1 and by0 < ay1:
                    raise ValueError(
                        f"layout {self.name!r}: landmarks {i} {a.bounds} and {j} {b.bounds} overlap; "
                        "landmarks must be disjoint boxes"
                    )

    @property
    def n_landmarks(self) -> int:
        return len(self.landmarks)

    @property
    def walls(self) -> tuple[tuple[float, float, float, float], ...]:
        """Wall boxes (xmin, ymin, xmax, ymax) in observation order: top, bottom, left, right."""
        s, h = self.room_size, WALL_THICKNESS / 2
        return (
            (-h, -h, s + h, h),
            (-h, s - h, s + h, s + h),
            (-h, -h, h, s + h),
            (s - h, -h, s + h, s + h),
        )


RED, GREEN, BLUE = (255, 0, 0), (0, 255, 0), (0, 0, 255)
WHITE, CYAN, PURPLE = (255, 255, 255), (0, 255, 255), (150, 0, 200)

LAYOUTS: dict[str, Layout] = {}


def register_layout(layout: Layout, overwrite: bool = False) -> Layout:
    """Make ``layout`` available by name to :func:`get_layout`, the envs and the configs."""
    if layout.name in LAYOUTS and not overwrite:
        raise ValueError(f"a layout named {layout.name!r} exists already; pass overwrite=True to replace it")
    LAYOUTS[layout.name] = layout
    return layout


register_layout(
    Layout(
        "landmarks3",
        (
            Landmark((15, 350), (30, 100), RED),
            Landmark((200, 15), (100, 30), BLUE),
            Landmark((385, 350), (30, 100), WHITE),
        ),
        max_steps=250,
    )
)
register_layout(
    Layout(
        "landmarks6",
        (
            Landmark((50, 390), (100, 20), RED),
            Landmark((10, 200), (20, 100), GREEN),
            Landmark((50, 10), (100, 20), WHITE),
            Landmark((350, 10), (100, 20), CYAN),
            Landmark((390, 200), (20, 100), BLUE),
            Landmark((350, 390), (100, 20), PURPLE),
        ),
        max_steps=500,
    )
)


def get_layout(layout: str | Layout) -> Layout:
    """A registered layout by name, or ``layout`` itself when it is a :class:`Layout`."""
    if isinstance(layout, Layout):
        return layout
    if layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}; known layouts: {sorted(LAYOUTS)} (or pass a Layout)")
    return LAYOUTS[layout]
