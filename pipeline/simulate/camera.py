"""A handheld camera: pose and perspective, vignetting, exposure, noise, Bayer mosaic.

Turns the noise-free camera-RGB scene (:mod:`pipeline.simulate.scene`) into the raw CFA
values a real sensor would record (docs/architecture.md §2): a pinhole camera tilted up to
``tilt_max_deg`` off the sheet normal, cos⁴-like vignetting and a gentle light gradient,
shot noise (full well) and read noise, quantisation to 12–14 bits, RGGB mosaic.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.capture.sheet import SheetLayout, mm_to_px_matrix
from pipeline.colorimetry.spectra import COLORIMETER


@dataclass(frozen=True)
class SensorSpec:
    """Raw format of a simulated camera body."""

    width: int
    height: int
    bits: int
    black_level: int
    full_well_e: float
    read_noise_dn: float

    @property
    def white_level(self) -> int:
        return 2**self.bits - 1


SENSORS: dict[str, SensorSpec] = {
    "Nikon 5100 (NPL)": SensorSpec(2048, 3072, 14, 600, 24000.0, 2.5),
    "Sigma SDMerill (NPL)": SensorSpec(2048, 3072, 14, 512, 30000.0, 2.0),
    COLORIMETER: SensorSpec(2048, 3072, 14, 600, 24000.0, 2.5),
}
CFA_PATTERN = "RGGB"


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix about a unit axis (Rodrigues)."""
    matrix, _ = cv2.Rodrigues(np.asarray(axis, dtype=np.float64) * angle)
    return matrix


def camera_homography(
    rng: np.random.Generator,
    sheet: SheetLayout,
    sensor: SensorSpec,
    tilt_max_deg: float,
    fill: float = 0.86,
) -> tuple[np.ndarray, dict]:
    """A random handheld pose and the homography sheet mm → capture px it induces.

    The camera orbits the sheet centre: tilt up to ``tilt_max_deg`` about a random in-plane
    axis, a small roll, a small off-centre shift; the focal length is then set so the
    sheet fills ``fill`` of the frame.

    Returns
    -------
    H, pose
        3×3 homography and a JSON record of the pose.
    """
    tilt = np.deg2rad(rng.uniform(0.0, tilt_max_deg))
    azimuth = rng.uniform(0.0, 2 * np.pi)
    roll = np.deg2rad(rng.uniform(-6.0, 6.0))
    rotation = _rotation([0, 0, 1], roll) @ _rotation([np.cos(azimuth), np.sin(azimuth), 0.0], tilt)
    distance = 450.0
    centre = np.array([sheet.width_mm / 2, sheet.height_mm / 2])
    translation = np.array([0.0, 0.0, distance]) - rotation[:, :2] @ centre
    projective = np.column_stack([rotation[:, :2], translation])
    corners = np.array(
        [[0, 0], [sheet.width_mm, 0], [sheet.width_mm, sheet.height_mm], [0, sheet.height_mm]],
        dtype=np.float64,
    )
    cam = np.column_stack([corners, np.ones(4)]) @ projective.T
    xy = cam[:, :2] / cam[:, 2:]
    span = xy.max(axis=0) - xy.min(axis=0)
    focal = fill * min(sensor.width / span[0], sensor.height / span[1])
    mid = 0.5 * (xy.max(axis=0) + xy.min(axis=0))
    shift = rng.uniform(-0.5, 0.5, 2) * (1 - fill) * np.array([sensor.width, sensor.height])
    principal = np.array([(sensor.width - 1) / 2, (sensor.height - 1) / 2])
    offset = principal + shift - focal * mid
    K = np.array([[focal, 0, offset[0]], [0, focal, offset[1]], [0, 0, 1.0]])
    H = K @ projective
    H /= H[2, 2]
    pose = {
        "tilt_deg": float(np.rad2deg(tilt)),
        "azimuth_deg": float(np.rad2deg(azimuth)),
        "roll_deg": float(np.rad2deg(roll)),
        "focal_px": float(focal),
    }
    return H, pose


def project_scene(
    scene: np.ndarray,
    scene_px_per_mm: float,
    H_mm_to_capture: np.ndarray,
    sensor: SensorSpec,
    background_rgb: np.ndarray,
) -> np.ndarray:
    """Perspective image of the scene on the sensor (noise-free camera RGB)."""
    M = H_mm_to_capture @ np.linalg.inv(mm_to_px_matrix(scene_px_per_mm))
    # Light prefilter against aliasing: the scene is finer than the sensor.
    blurred = cv2.GaussianBlur(scene, (0, 0), 0.5)
    return cv2.warpPerspective(
        blurred,
        M,
        (sensor.width, sensor.height),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=tuple(float(v) for v in background_rgb),
    )


def illumination_falloff(rng: np.random.Generator, sensor: SensorSpec) -> np.ndarray:
    """Achromatic vignetting (≈ 18 % at the corners) times a gentle linear light gradient."""
    # A column and a row, broadcast: the same values as a full grid without its memory.
    y = np.arange(sensor.height, dtype=np.float32)[:, None]
    x = np.arange(sensor.width, dtype=np.float32)[None, :]
    cx, cy = (sensor.width - 1) / 2, (sensor.height - 1) / 2
    r2 = ((x - cx) ** 2 + (y - cy) ** 2) / (cx**2 + cy**2)
    vignette = 1.0 - 0.18 * r2
    direction = rng.uniform(0, 2 * np.pi)
    gradient = 1.0 + 0.04 * ((x - cx) / cx * np.cos(direction) + (y - cy) / cy * np.sin(direction))
    return (vignette * gradient).astype(np.float32)


def expose_and_mosaic(
    image: np.ndarray, sensor: SensorSpec, rng: np.random.Generator, exposure: float
) -> np.ndarray:
    """Raw CFA values: exposure, RGGB sampling, shot and read noise, quantisation.

    Parameters
    ----------
    image
        ``(H, W, 3)`` camera RGB on the sensor, where a perfect white at the frame centre
        reads 1 in its strongest channel.
    exposure
        Fraction of the raw range that such a white reaches.
    """
    channel = np.array([[0, 1], [1, 2]])  # RGGB
    mosaic = np.empty(image.shape[:2], np.float64)
    for dy in range(2):
        for dx in range(2):
            mosaic[dy::2, dx::2] = image[dy::2, dx::2, channel[dy, dx]]
    span = sensor.white_level - sensor.black_level
    signal_dn = np.clip(mosaic, 0.0, None) * exposure * span
    electrons_per_dn = sensor.full_well_e / span
    shot = rng.standard_normal(signal_dn.shape) * np.sqrt(signal_dn / electrons_per_dn)
    read = rng.standard_normal(signal_dn.shape) * sensor.read_noise_dn
    raw = np.round(signal_dn + shot + read + sensor.black_level)
    return np.clip(raw, 0, sensor.white_level).astype(np.uint16)


def dng_colour_matrix(rgb_d65: np.ndarray, XYZ: np.ndarray) -> np.ndarray:
    """DNG ColorMatrix1 (XYZ → camera, D65) fitted on chart patches, as a maker would.

    Normalised so that the D65 white maps to a camera neutral with maximum 1 (DNG spec).
    """
    matrix, *_ = np.linalg.lstsq(XYZ, rgb_d65, rcond=None)
    matrix = matrix.T
    white = matrix @ np.array([0.95047, 1.0, 1.08883])
    return matrix / white.max()
