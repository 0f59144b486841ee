"""Measured paints and the synthetic compositing charts made from them (dissertation §5.4).

``pipeline/pigment/data/golden_acrylic_KS.csv`` (shipped with the package, MIT; credit in
``data/LICENSE.md``): spectral K and S of 19 Golden acrylics (380–750 nm, 10 nm). As in
§5.4, each of N base pigments is a random mixture of five primaries (Phthalo Blue, Pyrrole
Red, Hansa Yellow Opaque, Bone Black, Titanium White); row i is pigment i as one layer on
the substrate, column j is pigment j glazed over it, plus a base row and column on the bare
substrate; layers have a fixed thickness in the data's own units (Titanium White's S ≈ 1
per unit thickness): *thin* h = 0.25, *thick* h = 0.75; D65, CIE 1931 2° observer, an ideal
white substrate → exact CIELAB tables.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.colorimetry.colour_science import colour
from pipeline.errors import InputError
from pipeline.pigment.km import SpectralWeights, layer_reflectance

PRIMARIES = ("PhthaloBlueRedShade", "PyrroleRed", "HansaYellowOpaque", "BoneBlack", "TitaniumWhite")
THICKNESS = {"thin": 0.25, "thick": 0.75}


@dataclass(frozen=True)
class Paints:
    """Measured KM coefficients: ``K`` and ``S`` are ``(n_paints, n_wavelengths)``."""

    names: tuple[str, ...]
    wavelengths_nm: np.ndarray
    K: np.ndarray
    S: np.ndarray

    def select(self, names: tuple[str, ...]) -> Paints:
        index = [self.names.index(n) for n in names]
        return Paints(names, self.wavelengths_nm, self.K[index], self.S[index])


DEFAULT_PAINTS_CSV = Path(__file__).resolve().parent / "data" / "golden_acrylic_KS.csv"
"""The measured paints shipped with the package."""


def read_paints(path: Path | None = None) -> Paints:
    """Read the ``pigment, colour_index, wavelength_nm, K, S`` table.

    Raises
    ------
    InputError
        The file is missing or not such a table.
    """
    path = DEFAULT_PAINTS_CSV if path is None else Path(path)
    if not path.is_file():
        raise InputError(
            path,
            "measured paint K/S table not found",
            f"pass --paints, or check the table shipped at {DEFAULT_PAINTS_CSV}",
        )
    fix = "give a UTF-8 CSV with columns pigment, wavelength_nm, K, S (see the shipped table)"
    rows: dict[str, dict[float, tuple[float, float]]] = {}
    line = 1
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            for line, row in enumerate(csv.DictReader(handle), start=2):
                values = [float(row[c]) for c in ("wavelength_nm", "K", "S")]
                if not (np.all(np.isfinite(values)) and min(values) >= 0 and row["pigment"]):
                    raise InputError(path, f"line {line}: a negative or non-finite value", fix)
                rows.setdefault(row["pigment"], {})[values[0]] = (values[1], values[2])
    except (UnicodeDecodeError, csv.Error) as exc:
        raise InputError(path, f"not a readable CSV ({exc})", fix) from exc
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(path, f"line {line}: a missing column or a non-number", fix) from exc
    names = tuple(sorted(rows))
    if not names or any(sorted(rows[n]) != sorted(rows[names[0]]) for n in names):
        raise InputError(path, "no paints, or paints measured at different wavelengths", fix)
    wavelengths = np.array(sorted(rows[names[0]]))
    if len(wavelengths) < 3:
        raise InputError(path, f"{len(wavelengths)} wavelengths (a spectrum needs many)", fix)
    K = np.array([[rows[n][w][0] for w in wavelengths] for n in names])
    S = np.array([[rows[n][w][1] for w in wavelengths] for n in names])
    return Paints(names, wavelengths, K, S)


def select_paints(paints: Paints, names: list[str] | tuple[str, ...], where: Path) -> Paints:
    """The named paints of a table.

    Raises
    ------
    InputError
        A name the table ``where`` does not hold (the message lists the ones it does).
    """
    unknown = [n for n in names if n not in paints.names]
    if unknown:
        raise InputError(
            where,
            f"no paint named {', '.join(unknown)}",
            f"choose among {', '.join(paints.names)}",
        )
    return paints.select(tuple(names))


def d65_weights(wavelengths_nm: np.ndarray) -> SpectralWeights:
    """Reflectance → XYZ under D65 (CIE 1931 2°) at the given wavelengths (Riemann sum)."""
    shape = colour.SpectralShape(wavelengths_nm[0], wavelengths_nm[-1], 10)
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"].copy().align(shape)
    d65 = colour.SDS_ILLUMINANTS["D65"].copy().align(shape)
    matrix = d65.values[:, None] * cmfs.values
    return SpectralWeights(np.asarray(wavelengths_nm, float), matrix / matrix[:, 1].sum())


@dataclass(frozen=True)
class ChartTable:
    """A compositing chart's true colours: base ``B`` (N, 3), composites ``C`` (N, N, 3)
    (``C[i, j]`` = j glazed over i), substrate ``S`` (3,), all CIELAB; and spectra."""

    B: np.ndarray
    C: np.ndarray
    S: np.ndarray
    concentrations: np.ndarray
    thickness: float


def synthetic_chart(
    paints: Paints, n: int, thickness: float, seed: int, weights: SpectralWeights
) -> ChartTable:
    """§5.4 synthetic chart: N random mixtures of the five primaries, KM layering, D65."""
    rng = np.random.default_rng(seed)
    primaries = paints.select(PRIMARIES)
    concentrations = rng.dirichlet(np.full(len(PRIMARIES), 0.7), n)
    A = concentrations @ primaries.K
    S = concentrations @ primaries.S
    substrate = np.ones(len(paints.wavelengths_nm))
    base = layer_reflectance(A, S, thickness, substrate)  # (N, L)
    composite = layer_reflectance(A[None, :, :], S[None, :, :], thickness, base[:, None, :])
    return ChartTable(
        B=weights.Lab(base),
        C=weights.Lab(composite),
        S=weights.Lab(substrate),
        concentrations=concentrations,
        thickness=thickness,
    )
