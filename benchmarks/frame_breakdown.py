"""Where a textured frame's time goes: the bench's frame over fields and clouds with the contrast
detector (harness.tools.bench.SCENE_BENCH), each stage timed around its own call, medians in ms
over the frames, one core.

    python benchmarks/frame_breakdown.py [--frames 200]

The frame's stages (perceive: render, detect, associate, and the truth the scorer needs), then
the detector's (noise, saturation, contrast maps, candidates, ranking, measuring), timed inside
detect_by_contrast on the frames the run rendered; its last line is the whole call."""

import argparse
import collections
import time

import numpy as np

import harness.perception.contrast as contrast
import harness.perception.rendered as rendered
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


DETECTOR_STAGES = {  # contrast.py's own names for its stages, as detect_by_contrast calls them
    "frame_noise_dn": "noise",
    "saturated_pixels": "saturation",
    "contrast_units": "contrast maps",
    "find_candidates": "candidates",
    "_most_contrasted": "ranking",
    "_measured": "measuring",
}


def detector_stages(images, repeats: int = 3) -> dict:
    """detect_by_contrast itself run on ``images``, each of its stages timed where it calls it
    (the module's names wrapped for the while), summed over a frame's calls: medians a frame,
    and the whole call."""
    per_call = collections.defaultdict(list)
    originals = {name: getattr(contrast, name) for name in DETECTOR_STAGES}
    for name, label in DETECTOR_STAGES.items():
        setattr(contrast, name, timed(per_call, label, originals[name]))
    frames = collections.defaultdict(list)
    try:
        whole = timed(per_call, "the whole call", contrast.detect_by_contrast)
        for _ in range(repeats):
            for image, args, kwargs in images:
                whole(image, *args, **kwargs)
                for label, v in per_call.items():  # this frame's calls of each stage
                    frames[label].append(sum(v))
                per_call.clear()
    finally:
        for name, fn in originals.items():
            setattr(contrast, name, fn)
    return {label: float(np.median(v)) * 1e3 for label, v in frames.items()}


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
