"""``lfr calibrate-step IMAGE --distance-mm D [--config FILE]``: print the mm-per-pixel factor.

IMAGE is any file OpenCV reads (PNG, JPEG, ...) showing the two markers ``D`` mm apart.
``--config`` is the vision YAML; its ``step_length`` section (or, if it has none, the whole
file) gives the segmentation parameters, so calibration segments exactly like the service.
Without it the defaults of :class:`StepLengthParams` apply. The result goes to stdout as a
YAML line to paste into the ``step_length`` section; exit 0 on success, 2 on bad input
(unreadable image or config, markers not found, a non-positive distance).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import cv2
import yaml
from pydantic import ValidationError

from services.vision.calibrate import CalibrationError, mm_per_px_from_frame
from services.vision.step_length import StepLengthParams

EXIT_OK = 0
EXIT_BAD_INPUT = 2


class _BadInput(Exception):
    """Input the user has to fix; the message says what."""


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``calibrate-step`` command to the ``lfr`` CLI."""
    parser = subparsers.add_parser(
        "calibrate-step",
        help="compute the step-length mm_per_px from a frame with markers a known distance apart",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("image", type=Path, help="image file showing the two markers")
    parser.add_argument(
        "--distance-mm", type=float, required=True, help="true centre-to-centre distance [mm]"
    )
    parser.add_argument("--config", type=Path, default=None, help="vision YAML config file")
    parser.set_defaults(func=calibrate_step)


def load_params(path: Path | None) -> StepLengthParams:
    """Segmentation parameters from a vision YAML file (``step_length`` section or whole)."""
    if path is None:
        return StepLengthParams()
    try:
        raw: Any = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise _BadInput(f"cannot read config {path}: {exc}") from exc
    if not isinstance(raw, dict):
        raise _BadInput(f"config {path} is not a mapping")
    section = raw.get("step_length", raw)
    try:
        return StepLengthParams.model_validate(section)
    except ValidationError as exc:
        raise _BadInput(f"invalid step_length parameters in {path}:\n{exc}") from exc


def _read_image(path: Path) -> Any:
    frame = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if frame is None:
        raise _BadInput(f"cannot read image {path}")
    return frame


def calibrate_step(args: argparse.Namespace) -> int:
    """Handler of ``lfr calibrate-step``; returns the process exit code."""
    try:
        params = load_params(args.config)
        frame = _read_image(args.image)
        mm_per_px = mm_per_px_from_frame(frame, args.distance_mm, params)
    except (_BadInput, CalibrationError) as exc:
        print(f"calibrate-step: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    distance_px = args.distance_mm / mm_per_px
    print(f"# {args.image}: markers {distance_px:.2f} px apart for {args.distance_mm:g} mm")
    print(f"mm_per_px: {mm_per_px:.6f}")
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry point (``python -m tools.calibrate calibrate-step ...``)."""
    parser = argparse.ArgumentParser(prog="lfr")
    register(parser.add_subparsers(required=True))
    args = parser.parse_args(argv)
    code: int = args.func(args)
    return code


if __name__ == "__main__":
    sys.exit(main())
