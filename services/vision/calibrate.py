"""Step-length calibration: mm per pixel from a frame with markers a known distance apart.

Place the two toe markers ``distance_mm`` apart (centre to centre, measured with a ruler)
on the foot plane the camera watches, grab one frame, and

    mm_per_px = distance_mm / centroid distance [px]

with the centroids found by the same segmentation as the live pipeline
(:func:`services.vision.step_length.measure`), so the factor matches what the service will
measure. The factor is only valid for the camera pose and resolution of that frame.
"""

from __future__ import annotations

import numpy as np

from services.vision.step_length import StepLengthParams, measure

#: Below this centroid distance a pixel of centroid error is over 5 % of the result.
MIN_DISTANCE_PX = 20.0


class CalibrationError(Exception):
    """Base of every error raised by this module."""


class MarkersNotFoundError(CalibrationError):
    """The calibration frame does not show exactly two usable markers."""


class BadDistanceError(CalibrationError):
    """The reference distance or the measured pixel distance cannot give a factor."""


def mm_per_px_from_frame(
    frame_bgr: np.ndarray, distance_mm: float, params: StepLengthParams
) -> float:
    """Calibration factor [mm/px] from one frame with markers ``distance_mm`` apart."""
    if not distance_mm > 0:
        raise BadDistanceError(f"reference distance must be positive, got {distance_mm} mm")
    result = measure(frame_bgr, params)
    if result.distance_px is None:
        raise MarkersNotFoundError(
            f"found {result.markers_found} marker(s), need 2: check the HSV range, "
            "the lighting and min_blob_area_px"
        )
    if result.distance_px < MIN_DISTANCE_PX:
        raise BadDistanceError(
            f"markers only {result.distance_px:.1f} px apart (< {MIN_DISTANCE_PX} px): "
            "move them further apart"
        )
    return distance_mm / result.distance_px


def calibrated(params: StepLengthParams, mm_per_px: float) -> StepLengthParams:
    """A copy of ``params`` with the new calibration factor (validated)."""
    return StepLengthParams.model_validate({**params.model_dump(), "mm_per_px": mm_per_px})
