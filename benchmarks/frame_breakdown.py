"""Where a textured frame's time goes: the bench's frame over fields and clouds with the contrast
detector (harness.tools.bench.SCENE_BENCH), each stage timed around its own call, medians in ms
over the frames, one core.

    python benchmarks/frame_breakdown.py [--frames 200]

The frame's stages (perceive: render, detect, associate, and the truth the scorer needs), then
the detector's: noise, saturation, contrast maps, candidates, ranking, measuring. The detector's
stages are timed again on the frames the run rendered, so their sum is the detector's time
without the wrappers' overhead (its last line)."""

import argparse
import collections
import time

import numpy as np

import harness.perception.contrast as contrast
import harness.perception.rendered as rendered
from harness.perception.components import find_candidates
from harness.perception.render import tone_dn, undistorted_pixel_grid
from harness.perception.types import OBSTACLE
from harness.tools.bench import SCENE_BENCH, frame_pipeline_ms


def timed(times, label, fn):
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        times[label].append(time.perf_counter() - t0)
        return out

    return wrapper


def frame_stages(frames: int) -> tuple[dict, list]:
    times, images = collections.defaultdict(list), []
    detect = rendered.detect_by_contrast

    def keep(image, *args, **kwargs):
        images.append((image, args, kwargs))
        return detect(image, *args, **kwargs)

    originals = (rendered.render, rendered.detect_by_contrast, rendered.RenderedPerception._truth)
    rendered.render = timed(times, "render", rendered.render)
    rendered.detect_by_contrast = timed(times, "detect", keep)
    rendered.RenderedPerception._truth = timed(times, "truth", rendered.RenderedPerception._truth)
    try:
        frame_ms = frame_pipeline_ms(frames, SCENE_BENCH)[0]
    finally:
        rendered.render, rendered.detect_by_contrast, rendered.RenderedPerception._truth = originals
    stages = {k: float(np.median(v[20:])) * 1e3 for k, v in times.items()}
    stages["associate and the rest"] = frame_ms - sum(stages.values())
    stages["frame"] = frame_ms
    return stages, images[20:]


def detector_stages(images, repeats: int = 3) -> dict:
    times = collections.defaultdict(list)

    def run(label, fn, *args):
        t0 = time.perf_counter()
        out = fn(*args)
        times[label].append(time.perf_counter() - t0)
        return out

    for _ in range(repeats):
        for image, (optics, min_area, effects, _sun), _ in images:
            grid = undistorted_pixel_grid(optics)
            noise = run("noise", contrast.frame_noise_dn, image)
            white = float(tone_dn(255.0, effects)) - contrast.SATURATION_MARGIN_DN
            saturated, _box = run("saturation", contrast.saturated_pixels, image, white)
            floor = max(contrast.MIN_CONTRAST_DN, contrast.NOISE_K * noise)
            units = run("contrast maps", contrast.contrast_units, image, floor)
            for dark in (True, False):
                scale = contrast.POOL_PX
                labels, stats, ids = run(
                    "candidates", find_candidates, units[dark], 1.0, optics.width_px, scale, True
                )
                kept = run("ranking", contrast._most_contrasted, stats, ids, contrast.MAX_CANDIDATES)
                args = (OBSTACLE, dark, labels, stats, kept, scale, image, saturated, optics, grid, min_area)
                run("measuring", contrast._measured, *args)
    per_frame = {
        k: float(np.median(np.asarray(v).reshape(repeats * len(images), -1).sum(axis=1))) * 1e3
        for k, v in times.items()
    }
    per_frame["sum"] = sum(per_frame.values())
    return per_frame


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--frames", type=int, default=200)
    args = parser.parse_args()
    stages, images = frame_stages(args.frames)
    print("the frame (perceive), median ms:")
    for k, v in stages.items():
        print(f"  {k:24s} {v:6.3f}")
    print("the contrast detector on those frames, median ms a frame:")
    for k, v in detector_stages(images[:: max(1, len(images) // 40)]).items():
        print(f"  {k:24s} {v:6.3f}")


if __name__ == "__main__":
    main()
