"""Write a minimal Bayer DNG that LibRaw (rawpy) decodes bit-exactly.

The simulator's output format (docs/architecture.md §2): an uncompressed 16-bit CFA image with
the DNG tags that change the decode (docs/stack-notes.md, "rawpy / LibRaw"), written atomically.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np
import tifffile

from pipeline.atomic import atomic_path

_CFA_CODES = {"R": 0, "G": 1, "B": 2}
_CALIBRATION_ILLUMINANT_D65 = 21


def _rationals(values: np.ndarray, denominator: int = 1_000_000) -> list[int]:
    """Flatten values to (numerator, denominator) pairs as TIFF (S)RATIONAL wants."""
    out: list[int] = []
    for v in np.ravel(values):
        f = Fraction(float(v)).limit_denominator(denominator)
        out.extend([f.numerator, f.denominator])
    return out


def write_dng(
    path: Path,
    mosaic: np.ndarray,
    *,
    cfa_pattern: str,
    black_level: int,
    white_level: int,
    xyz_to_camera: np.ndarray,
    as_shot_neutral: np.ndarray,
    make: str,
    model: str,
) -> None:
    """Write a CFA mosaic as a DNG 1.4 file.

    Parameters
    ----------
    path
        Output file; written to a temporary name and renamed.
    mosaic
        ``(H, W)`` uint16 raw values including the black level.
    cfa_pattern
        The 2×2 CFA as four letters in row order, e.g. ``"RGGB"``.
    black_level, white_level
        Raw black and saturation values.
    xyz_to_camera
        DNG ColorMatrix1 (XYZ → camera native RGB) for D65.
    as_shot_neutral
        Camera-native RGB of a neutral under the scene light (DNG AsShotNeutral).
    make, model
        Camera identification written to Make/Model/UniqueCameraModel.
    """
    pattern = tuple(_CFA_CODES[c] for c in cfa_pattern)
    extratags = [
        (50706, 1, 4, (1, 4, 0, 0), True),  # DNGVersion
        (50707, 1, 4, (1, 1, 0, 0), True),  # DNGBackwardVersion
        (271, 2, 0, make, True),  # Make
        (272, 2, 0, model, True),  # Model
        (50708, 2, 0, f"{make} {model}", True),  # UniqueCameraModel
        (33421, 3, 2, (2, 2), True),  # CFARepeatPatternDim
        (33422, 1, 4, pattern, True),  # CFAPattern
        (50710, 1, 3, (0, 1, 2), True),  # CFAPlaneColor
        (50711, 3, 1, (1,), True),  # CFALayout: rectangular
        (50713, 3, 2, (1, 1), True),  # BlackLevelRepeatDim
        (50714, 4, 1, (int(black_level),), True),  # BlackLevel
        (50717, 4, 1, (int(white_level),), True),  # WhiteLevel
        (50721, 10, 9, tuple(_rationals(xyz_to_camera)), True),  # ColorMatrix1
        (50728, 5, 3, tuple(_rationals(as_shot_neutral)), True),  # AsShotNeutral
        (50778, 3, 1, (_CALIBRATION_ILLUMINANT_D65,), True),  # CalibrationIlluminant1
    ]
    with atomic_path(Path(path)) as tmp:
        tifffile.imwrite(
            tmp,
            np.ascontiguousarray(mosaic, dtype=np.uint16),
            photometric=32803,  # CFA
            planarconfig="contig",
            compression=None,
            subfiletype=0,
            software=False,
            metadata=None,
            extratags=extratags,
        )
