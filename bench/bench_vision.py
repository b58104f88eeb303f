"""Vision benchmark: frames per second of ``measure`` at 640×480 on one core vs a bare baseline.

Run: ``.venv/bin/python bench/bench_vision.py [--frames N] [--repeats R]``

The baseline is the least any colour-marker pipeline must do: ``cv2.cvtColor`` to HSV,
``cv2.inRange`` (two ranges ORed when the hue wraps, as red does) and one ``cv2.moments``
of the mask, which gives a single centroid and cannot tell two markers apart. ``measure``
adds the opening, the cropped closing and labelling, and the two-largest selection. Both
run on the same simulated frames (two markers, noise, lighting; a third set adds red clutter
in opposite corners, the worst case for the cropped labelling), interleaved, in the same
process with ``cv2.setNumThreads(1)``; the best of ``R`` repeats is reported, since the
machines here are shared and only the ratio between the two is meaningful.
Targets (docs/benchmarks.md): ≥ 300 fps, overhead ≤ 1.5× the baseline.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import cv2
import numpy as np

from services.scenario import Scenario
from services.vision.sim_camera import SimCamera, SimCameraParams
from services.vision.step_length import StepLengthParams, marker_mask, measure

SWEEP = Scenario.model_validate(
    {
        "name": "bench_sweep",
        "noise": {"step_length_mm": 2.0},
        "segments": [
            {
                "label": "sweep",
                "duration_s": 10.0,
                "intention": "move",
                "force_n": [0, 0, 0],
                "step_length_mm": 60.0,
                "step_length_end_mm": 700.0,
            },
        ],
    }
)


def baseline(params: StepLengthParams) -> Callable[[np.ndarray], object]:
    """cvtColor + inRange (+ OR for a wrapping hue) + moments: the bare minimum."""
    lo, hi = np.array(params.hsv_lower, np.uint8), np.array(params.hsv_upper, np.uint8)
    hi_end = np.array((179, hi[1], hi[2]), np.uint8)
    lo_start = np.array((0, lo[1], lo[2]), np.uint8)

    def run(frame: np.ndarray) -> object:
        hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
        if params.hue_wraps:
            mask = cv2.bitwise_or(cv2.inRange(hsv, lo, hi_end), cv2.inRange(hsv, lo_start, hi))
        else:
            mask = cv2.inRange(hsv, lo, hi)
        return cv2.moments(mask, binaryImage=True)

    return run


def seconds_per_frame(fn: Callable[[np.ndarray], object], frames: list[np.ndarray]) -> float:
    start = time.perf_counter()
    for frame in frames:
        fn(frame)
    return (time.perf_counter() - start) / len(frames)


def compare(label: str, params: StepLengthParams, frames: list[np.ndarray], repeats: int) -> None:
    base_fn = baseline(params)
    pipe_fn: Callable[[np.ndarray], object] = lambda f: measure(f, params)  # noqa: E731
    mask_fn: Callable[[np.ndarray], object] = lambda f: marker_mask(f, params)  # noqa: E731
    base, pipe, mask = [], [], []
    for _ in range(repeats):  # interleaved so load changes hit all alike
        base.append(seconds_per_frame(base_fn, frames))
        pipe.append(seconds_per_frame(pipe_fn, frames))
        mask.append(seconds_per_frame(mask_fn, frames))
    b, p, m = min(base), min(pipe), min(mask)
    print(
        f"{label:<34} baseline {1 / b:6.0f} fps   measure {1 / p:6.0f} fps   "
        f"overhead {p / b:4.2f}x   [us/frame: baseline {b * 1e6:.0f}, measure {p * 1e6:.0f}"
        f" of which HSV mask {m * 1e6:.0f}]"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300, help="distinct frames per pass")
    parser.add_argument("--repeats", type=int, default=7, help="passes; the best is kept")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    print(
        f"OpenCV {cv2.__version__}, threads {cv2.getNumThreads()}, 640x480, "
        f"{args.frames} frames x {args.repeats} repeats (best pass)"
    )

    red_camera = SimCamera(SWEEP, SimCameraParams(), seed=0)
    red = [red_camera.frame_at(10.0 * k / args.frames).frame_bgr for k in range(args.frames)]
    green_params = SimCameraParams(marker_bgr=(40, 190, 40))
    green_camera = SimCamera(SWEEP, green_params, seed=0)
    green = [green_camera.frame_at(10.0 * k / args.frames).frame_bgr for k in range(args.frames)]

    found = sum(measure(f, StepLengthParams()).valid for f in red)
    print(f"sanity: two markers found in {found}/{len(red)} red frames")
    compare("red markers (hue wraps, 2 ranges)", StepLengthParams(), red, args.repeats)
    green_range = StepLengthParams(hsv_lower=(45, 120, 70), hsv_upper=(75, 255, 255))
    compare("green markers (one range)", green_range, green, args.repeats)
    # Worst case for the crop: red clutter in opposite corners makes the box the whole frame.
    cluttered = [f.copy() for f in red]
    for frame in cluttered:
        cv2.circle(frame, (12, 12), 8, (40, 40, 200), -1)
        cv2.circle(frame, (627, 467), 8, (40, 40, 200), -1)
    compare("red, clutter in corners (no crop)", StepLengthParams(), cluttered, args.repeats)


if __name__ == "__main__":
    main()
