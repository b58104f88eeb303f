"""Calibration round trip (draw at a known scale, recover it, measure with it) and the CLI."""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from services.vision.calibrate import (
    BadDistanceError,
    MarkersNotFoundError,
    calibrated,
    mm_per_px_from_frame,
)
from services.vision.step_length import StepLengthParams, measure
from tools import calibrate as calibrate_cli

W, H = 640, 480
RED = (40, 40, 200)


def frame_with(centres_px: list[tuple[float, float]], diameter_px: float = 24.0) -> np.ndarray:
    image: np.ndarray = np.empty((H, W, 3), np.uint8)
    image[:] = (95, 105, 115)
    for x, y in centres_px:
        cv2.circle(
            image, (round(x * 16), round(y * 16)), round(diameter_px * 8), RED, -1, cv2.LINE_AA, 4
        )
    noise = np.random.default_rng(3).normal(0, 4, image.shape)
    out: np.ndarray = np.clip(image + noise, 0, 255).astype(np.uint8)
    return out


@pytest.mark.parametrize("true_mm_per_px", [0.8, 1.25, 2.1])
def test_round_trip_recovers_the_scale_and_measures_other_distances(true_mm_per_px):
    # Calibration target: markers 400 mm apart at the true scale.
    ref_px = 400.0 / true_mm_per_px
    target = frame_with([(320 - ref_px / 2, 241.3), (320 + ref_px / 2, 241.3)])
    factor = mm_per_px_from_frame(target, 400.0, StepLengthParams())
    assert factor == pytest.approx(true_mm_per_px, rel=2e-3)
    params = calibrated(StepLengthParams(), factor)
    for distance_mm in (60.0, 150.0, 330.0):
        px = distance_mm / true_mm_per_px
        frame = frame_with([(300.0, 240 - px / 2), (300.0, 240 + px / 2)])
        measured = measure(frame, params).step_length_mm
        # Centroids are good to about 0.3 px, so the bound scales with the pixel size.
        assert measured is not None and abs(measured - distance_mm) < 0.4 * true_mm_per_px


def test_one_marker_cannot_calibrate():
    with pytest.raises(MarkersNotFoundError, match="found 1 marker"):
        mm_per_px_from_frame(frame_with([(320.0, 240.0)]), 300.0, StepLengthParams())


@pytest.mark.parametrize("distance_mm", [0.0, -10.0, float("nan")])
def test_non_positive_distance_is_rejected(distance_mm):
    frame = frame_with([(200.0, 240.0), (400.0, 240.0)])
    with pytest.raises(BadDistanceError):
        mm_per_px_from_frame(frame, distance_mm, StepLengthParams())


def test_markers_too_close_for_a_usable_factor():
    frame = frame_with([(300.0, 240.0), (315.0, 240.0)], diameter_px=10.0)
    with pytest.raises(BadDistanceError, match="px apart"):
        mm_per_px_from_frame(frame, 20.0, StepLengthParams(min_blob_area_px=20))


def test_calibrated_keeps_the_other_fields_and_validates():
    base = StepLengthParams(min_blob_area_px=99)
    assert calibrated(base, 0.5) == base.model_copy(update={"mm_per_px": 0.5})
    with pytest.raises(ValueError):
        calibrated(base, -1.0)


# --- lfr calibrate-step -------------------------------------------------------------------


def run_cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="lfr")
    calibrate_cli.register(parser.add_subparsers(required=True))
    args = parser.parse_args(argv)
    code: int = args.func(args)
    return code


@pytest.fixture
def target_png(tmp_path: Path) -> Path:
    path = tmp_path / "target.png"
    cv2.imwrite(str(path), frame_with([(170.0, 240.0), (470.0, 240.0)]))  # 300 px apart
    return path


def test_cli_prints_the_factor(target_png, capsys):
    assert run_cli(["calibrate-step", str(target_png), "--distance-mm", "450"]) == 0
    printed = yaml.safe_load(capsys.readouterr().out)
    assert printed["mm_per_px"] == pytest.approx(1.5, rel=2e-3)


def test_cli_uses_the_step_length_section_of_the_config(target_png, tmp_path, capsys):
    config = tmp_path / "vision.yaml"
    # A green range cannot see the red markers: exit 2 proves the config was applied.
    config.write_text(
        yaml.safe_dump({"step_length": {"hsv_lower": [45, 120, 70], "hsv_upper": [75, 255, 255]}})
    )
    code = run_cli(
        ["calibrate-step", str(target_png), "--distance-mm", "450", "--config", str(config)]
    )
    assert code == 2
    assert "found 0 marker" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("make_args", "message"),
    [
        (lambda d: [str(d / "missing.png"), "--distance-mm", "300"], "cannot read image"),
        (lambda d: [str(d / "target.png"), "--distance-mm", "0"], "must be positive"),
        (
            lambda d: [
                str(d / "target.png"),
                "--distance-mm",
                "300",
                "--config",
                str(d / "bad.yaml"),
            ],
            "invalid step_length",
        ),
        (lambda d: [str(d / "one.png"), "--distance-mm", "300"], "need 2"),
    ],
)
def test_cli_bad_input_exits_2_with_a_message(make_args, message, target_png, capsys):
    folder = target_png.parent
    (folder / "bad.yaml").write_text("step_length:\n  mm_per_px: -3\n")
    cv2.imwrite(str(folder / "one.png"), frame_with([(320.0, 240.0)]))
    assert run_cli(["calibrate-step", *make_args(folder)]) == 2
    assert message in capsys.readouterr().err


def test_standalone_main_runs_the_command(target_png, capsys):
    assert calibrate_cli.main(["calibrate-step", str(target_png), "--distance-mm", "300"]) == 0
    assert "mm_per_px: 1.0" in capsys.readouterr().out
