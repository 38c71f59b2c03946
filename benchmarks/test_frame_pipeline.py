"""The rendered camera's frame pipeline, apart from the unit tests:

    pytest benchmarks/test_frame_pipeline.py --benchmark-only

One 640 x 480 frame, default effects, three objects: two obstacles at 150 and 240 m and the
beacon at 400 m; render, detect, and both (the median is the number to quote). Pin one core
(``taskset -c 0``) to measure the one-core cost.
"""

import numpy as np
import pytest

from harness.perception.detect import detect
from harness.perception.render import render
from harness.perception.types import BEACON, OBSTACLE, Effects, Optics, RenderObject

OPTICS = Optics(695, 640, 480)
EFFECTS = Effects()
LEVEL_NORTH = np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])
OBJECTS = (
    RenderObject(OBSTACLE, "near", np.array([-20.0, 5.0, 150.0]), 5.0),
    RenderObject(OBSTACLE, "far", np.array([30.0, -3.0, 240.0]), 5.0),
    RenderObject(BEACON, "destination", np.array([5.0, 2.0, 400.0]), 3.0),
)


def render_frame():
    return render(OPTICS, EFFECTS, LEVEL_NORTH, OBJECTS)


@pytest.fixture(scope="module")
def image():
    return render_frame()  # also compiles the numba kernels


def test_render(benchmark, image):
    assert np.array_equal(benchmark(render_frame), image)


def test_detect(benchmark, image):
    assert len(benchmark(detect, image, OPTICS)) == 3


def test_render_and_detect(benchmark, image):
    blobs = benchmark(lambda: detect(render_frame(), OPTICS))
    assert sorted(b.kind for b in blobs) == [BEACON, OBSTACLE, OBSTACLE]
