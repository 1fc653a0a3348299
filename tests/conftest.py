import pytest
import torch

from torchrl_decimsap.envs import Landmark, Layout, LandmarksWorld

# Poses that touch the landmarks of landmarks3 (gap 1 px < 2.5 px margin), and a free spot.
AT_LANDMARK3 = {0: (47.0, 350.0), 1: (200.0, 47.0), 2: (353.0, 350.0)}
FREE3 = (200.0, 200.0)


@pytest.fixture
def open_world():
    """A 4000 x 4000 room with one far-away landmark, for free-flight dynamics."""

    def make(positions, headings=None):
        layout = Layout("open", (Landmark((3990, 3990), (10, 10)),), room_size=4000)
        pos = torch.tensor([positions], dtype=torch.float64)
        head = torch.zeros(1, pos.shape[1], dtype=torch.float64) if headings is None else torch.tensor([headings], dtype=torch.float64)
        world = LandmarksWorld(layout, 1, pos.shape[1])
        world.reset(torch.tensor([0]), pos, head)
        return world

    return make


@pytest.fixture
def agg():
    """matplotlib's Agg backend, as on a machine without a display (restored afterwards): no window opens."""
    import matplotlib.pyplot as plt

    before = plt.get_backend()
    plt.switch_backend("agg")
    yield plt
    plt.switch_backend(before)
