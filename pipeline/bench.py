"""Benchmarks (docs/architecture.md §0, speed): medians and a ratio to a baseline run alongside.

``python -m pipeline bench interactions``: seconds per smear pair and per smudge pair
(registration included) beside their baselines (vectorising the foreground alone; OpenCV
RANSAC on the same matches).

``python -m pipeline bench decode``: our full decode of a 6.3 MP simulated DNG (read,
demosaic, markers, rectification, flat field, white balance, colour correction, EXR +
preview + JSON) against rawpy's plain ``postprocess()`` of the same file; then seconds per
capture over the sample session.
"""

from __future__ import annotations

import copy
import json
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import rawpy

from pipeline.decode.stage import decode_capture, write_decoded
from pipeline.params import load_params
from pipeline.simulate.capture import simulate_capture


def _median_seconds(
    work: Callable[..., object], repeats: int, setup: Callable[[], object] | None = None
) -> float:
    """Median seconds of ``work()``, or of ``work(setup())`` with ``setup`` untimed."""
    times = []
    for _ in range(repeats):
        args = () if setup is None else (setup(),)
        start = time.perf_counter()
        work(*args)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def bench_decode(repeats: int = 5) -> int:
    """Time our decode against ``rawpy.postprocess()``; print medians and their ratio."""
    params = load_params("decode")
    with tempfile.TemporaryDirectory() as tmp:
        tmp_dir = Path(tmp)
        dng = simulate_capture(tmp_dir / "raw", medium="dry_brush", seed=11)

        def baseline() -> None:
            with rawpy.imread(str(dng)) as raw:
                raw.postprocess()

        def ours() -> None:
            write_decoded(decode_capture(dng, params), tmp_dir / "decoded")

        ours()  # warm-up: imports, OpenCV kernels, page cache
        baseline()
        t_base = _median_seconds(baseline, repeats)
        t_ours = _median_seconds(ours, repeats)
        megapixels = 2048 * 3072 / 1e6
        print(f"decode bench: {megapixels:.1f} MP simulated DNG, median of {repeats}")
        print(f"  rawpy postprocess() (baseline): {t_base:.3f} s")
        print(f"  our full decode:                {t_ours:.3f} s")
        print(f"  ratio ours / baseline:          {t_ours / t_base:.2f} (goal <= 2.0)")
        sample = sorted(Path("raw/sample").glob("*.dng"))
        if not sample:
            sample = [
                simulate_capture(tmp_dir / "sample", medium=m, seed=k)
                for k, m in enumerate(("dry_brush", "watercolour", "charcoal"))
            ]
        per_capture = [
            _median_seconds(lambda p=p: write_decoded(decode_capture(p, params), tmp_dir / "s"), 1)
            for p in sample
        ]
        print(
            f"  sample session: {len(sample)} captures, median "
            f"{statistics.median(per_capture):.3f} s per capture"
        )
    return 0


def bench_mask(repeats: int = 5) -> int:
    """Mask one simulated sheet (16 dry-brush exemplars, tilted up to 20°): time per capture
    and IoU against the simulator's truth. Baseline in the same run: one global Otsu
    threshold of the sheet's luminance (scikit-image), cut by the same exemplar boxes."""
    from dataclasses import replace

    import numpy as np
    from skimage.filters import threshold_otsu

    from pipeline.evaluation.mask_eval import evaluate_mask
    from pipeline.masking.paper import luminance
    from pipeline.masking.stage import mask_capture, read_decoded, write_exemplar

    params = load_params("mask")
    with tempfile.TemporaryDirectory() as tmp:
        tmp_dir = Path(tmp)
        dng = simulate_capture(tmp_dir / "raw", medium="dry_brush", seed=11, tilt_max_deg=20.0)
        write_decoded(decode_capture(dng, load_params("decode")), tmp_dir / "decoded")
        image, meta, stem = read_decoded(tmp_dir / "decoded" / f"{dng.stem}.exr")

        def ours():
            return mask_capture(image, meta, stem, params, "opaque")

        def otsu() -> np.ndarray:
            Y = luminance(image)
            return Y < threshold_otsu(Y)

        masked, dark = ours(), otsu()  # warm-up
        t_ours, t_otsu = _median_seconds(ours, repeats), _median_seconds(otsu, repeats)
        for exemplar in masked.exemplars:
            write_exemplar(tmp_dir / "ours", exemplar)
            x0, y0 = exemplar.record["bbox_px"][:2]
            h, w = exemplar.mask.shape
            cut = dark[y0 : y0 + h, x0 : x0 + w]
            write_exemplar(tmp_dir / "otsu", replace(exemplar, mask=cut, alpha=cut * 1.0))
        scores = {k: evaluate_mask(tmp_dir / k, tmp_dir / "raw") for k in ("ours", "otsu")}
    n = len(masked.exemplars)
    print(f"mask bench: one simulated {image.shape[1]}×{image.shape[0]} sheet, {n} exemplars")
    for label, key, t in (
        ("our mask stage", "ours", t_ours),
        ("global Otsu (baseline)", "otsu", t_otsu),
    ):
        iou = [r["iou"] for r in scores[key]]
        mae = [r["alpha_mae_inside_smoothed"] for r in scores[key]]
        print(
            f"  {label:22s} {t:6.3f} s per capture (median of {repeats}); IoU median "
            f"{np.median(iou):.3f} (min {min(iou):.3f}); alpha MAE inside {np.median(mae):.3f}"
        )
    print(f"  ratio ours / baseline: {t_ours / t_otsu:.1f}x the time")
    return 0


def _bench_exemplar(seed: int = 5):
    """A 512 × 512 exemplar at 10 px/mm: a wide dry-brush stroke, lightness and mask."""
    import numpy as np

    from pipeline.simulate.media import MEDIA, render_stroke
    from pipeline.simulate.strokes import random_stroke

    cell = (0.0, 0.0, 51.2, 51.2)
    geometry = random_stroke(np.random.default_rng(seed), cell, (7.0, 9.0))
    raster = render_stroke(geometry, MEDIA["dry_brush"], seed, 10.0, cell)
    lightness_L = 100.0 - 80.0 * raster.coverage
    return lightness_L, raster.coverage, raster.paint_region(10.0), geometry


def bench_vectorize(repeats: int = 5) -> int:
    """Spine solve (ours vs the explicit scipy graph and vs scikit-image's MCP on the same
    band) and the whole vectorize step."""
    import numpy as np

    from pipeline.vectorize.etf import edge_tangent_flow
    from pipeline.vectorize.graph_baseline import band_graph
    from pipeline.vectorize.spine import SpineWeights, dijkstra_etf, spine_graph
    from pipeline.vectorize.stage import vectorize_exemplar

    params = load_params("vectorize")
    weights = SpineWeights(params["w_f"], params["w_c"], params["p"], params["w_d"])
    lightness_L, alpha, mask, geometry = _bench_exemplar()
    start, end = geometry.spine_mm[0] * 10 - 0.5, geometry.spine_mm[-1] * 10 - 0.5
    tangent, _ = edge_tangent_flow(lightness_L / 100.0)

    def ours() -> None:
        dijkstra_etf(spine_graph(mask, tangent), start=start, end=end, weights=weights)

    def baseline() -> None:
        from scipy.sparse.csgraph import dijkstra

        from pipeline.vectorize.spine import fit_polynomial, snap_to_band

        graph = spine_graph(mask, tangent)
        w = mask.shape[1]
        (sx, sy), (ex, ey) = snap_to_band(graph.band, start), snap_to_band(graph.band, end)
        _, pred = dijkstra(
            band_graph(graph, weights), indices=sy * w + sx, return_predecessors=True
        )
        nodes = [ey * w + ex]
        while nodes[-1] != sy * w + sx:
            nodes.append(int(pred[nodes[-1]]))
        path = np.array([[n % w, n // w] for n in nodes[::-1]], float)
        fit_polynomial(path)

    def mcp() -> None:
        # scikit-image's MCP on the same band: node costs only (the direction-free centring
        # term), since MCP cannot weigh an edge by its alignment with the flow.
        from skimage.graph import MCP_Geometric

        from pipeline.vectorize.spine import snap_to_band

        graph = spine_graph(mask, tangent)
        cost = np.where(graph.band, 1.0 + weights.w_d * (1.0 - graph.centred), np.inf)
        (sx, sy), (ex, ey) = snap_to_band(graph.band, start), snap_to_band(graph.band, end)
        solver = MCP_Geometric(cost, fully_connected=True)
        solver.find_costs([(sy, sx)], [(ey, ex)])
        solver.traceback((ey, ex))

    def whole() -> None:
        vectorize_exemplar(lightness_L, alpha, mask, None, params)

    ours(), baseline(), mcp(), whole()  # warm-up (numba compiles or loads its cache)
    t_ours, t_base = _median_seconds(ours, repeats), _median_seconds(baseline, repeats)
    t_mcp = _median_seconds(mcp, repeats)
    t_whole = _median_seconds(whole, repeats)
    t_etf = _median_seconds(lambda: edge_tangent_flow(lightness_L / 100.0), repeats)
    print(f"vectorize bench: 512 x 512 exemplar, {int(mask.sum())} stroke px, median of {repeats}")
    print(f"  spine solve, ours (band + numba Dijkstra + quartic): {t_ours:.3f} s (goal <= 0.3)")
    print(f"  spine solve, baseline (numpy CSR graph + scipy):     {t_base:.3f} s")
    print(f"  ratio baseline / ours:                               {t_base / t_ours:.1f}x")
    print(f"  scikit-image MCP_Geometric, node costs only:         {t_mcp:.3f} s")
    print(f"  ratio MCP / ours:                                    {t_mcp / t_ours:.1f}x")
    print(f"  edge tangent flow alone:                             {t_etf:.3f} s")
    print(f"  whole vectorize step per exemplar:                   {t_whole:.3f} s (goal <= 1.0)")
    return 0


def _folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def bench_library(repeats: int = 5) -> int:
    """Library load, size, precompute speed and the whole sample build from RAW."""
    import numpy as np

    from pipeline.library import load
    from pipeline.precompute.fields import oriented_neighbourhoods
    from pipeline.precompute.stage import precompute_exemplar
    from pipeline.vectorize.stage import vectorize_exemplar

    releases = sorted(Path("processed/libraries").glob("*/*/library.json"))
    if not releases:
        print("no released libraries in processed/libraries: run ./run demo first")
        return 2
    largest = max((p.parent for p in releases), key=_folder_bytes)
    n = len(load(largest).exemplars)

    def eager() -> None:
        # Baseline: read every array of every exemplar up front.
        for f in sorted((largest / "exemplars").glob("*.npz")):
            with np.load(f) as npz:
                [npz[k] for k in npz.files]

    def lazy() -> None:
        assert load(largest).exemplars[0].features.shape[1] == 32

    eager(), lazy()
    t_lazy, t_eager = _median_seconds(lazy, repeats), _median_seconds(eager, repeats)
    print(f"library bench: largest sample library {largest} ({n} exemplars), median of {repeats}")
    print(f"  load (verify every checksum, arrays lazily): {t_lazy:.3f} s (goal <= 0.5)")
    print(f"  baseline, read every array eagerly:           {t_eager:.3f} s")
    print(f"  size on disk: {_folder_bytes(largest) / n / 1e6:.2f} MB per exemplar")

    params = load_params("vectorize")
    lightness_L, alpha, mask, _ = _bench_exemplar()
    v = vectorize_exemplar(lightness_L, alpha, mask, None, params)
    vector = {
        "spine": v.samples.tolist(),
        "u": np.linspace(0, 1, len(v.samples)).tolist(),
        "samples": [
            {"l": a.tolist(), "r": b.tolist()} for a, b in zip(v.left, v.right, strict=True)
        ],
    }
    uv = np.dstack([np.nan_to_num(v.uv), np.isfinite(v.uv[..., :1])]).astype(np.float32)
    l16 = np.round(lightness_L / 100 * 65535).astype(np.uint16)
    a16 = np.round(alpha * 65535).astype(np.uint16)
    t_pre = _median_seconds(lambda: precompute_exemplar(l16, a16, mask, uv, vector, True), repeats)
    image = lightness_L.astype(np.float32) / 100
    orientation = np.dstack([np.ones_like(image), np.zeros_like(image)])
    ys, xs = np.nonzero(mask)
    pixels = np.stack([xs, ys], axis=1)[:2000]

    def per_pixel() -> None:
        from scipy import ndimage

        for x, y in pixels:
            up, side = orientation[y, x], np.array([-orientation[y, x, 1], orientation[y, x, 0]])
            for a in range(-2, 3):
                for b in range(-2, 3):
                    p = np.array([x, y]) + a * up + b * side
                    ndimage.map_coordinates(image, [[p[1]], [p[0]]], order=1)

    t_loop = _median_seconds(per_pixel, 1) / len(pixels)
    t_vec = _median_seconds(lambda: oriented_neighbourhoods(image, orientation, pixels), repeats)
    t_vec /= len(pixels)
    print(f"  precompute of a 512 x 512 exemplar (SDF on): {t_pre:.3f} s")
    print(
        f"  oriented 5x5 neighbourhoods: {t_vec * 1e6:.2f} us/px vectorised, "
        f"{t_loop * 1e6:.0f} us/px per-pixel loop ({t_loop / t_vec:.0f}x)"
    )

    from pipeline.checkout import clone_checkout
    from pipeline.hashing import sha256_tree
    from pipeline.parallel import jobs

    with tempfile.TemporaryDirectory() as tmp:
        builds = {}
        for label, n_jobs in (("all cores", jobs()), ("one job", 1)):
            clone = clone_checkout(Path.cwd(), Path(tmp) / f"build-{len(builds)}")
            builds[label] = (clone, n_jobs, *_timed_repro(clone, {"PIPELINE_JOBS": str(n_jobs)}))
            if builds[label][2] is None:
                return 2
        (clone, n_jobs, total, stages), (serial_clone, _, serial_total, serial_stages) = (
            builds.values()
        )
        count = len(list((clone / "processed" / "libraries").glob("*/*/exemplars/*.npz")))
        identical = all(
            sha256_tree(clone / d) == sha256_tree(serial_clone / d)
            for d in ("raw/sample", "processed")
        )
    print(
        f"  whole sample build, RAW simulation to released libraries: {total:.0f} s for "
        f"{count} exemplars with {n_jobs} jobs (goal <= 60 s for ~25); one job "
        f"{serial_total:.0f} s ({serial_total / total:.2f}x); outputs byte-identical: "
        f"{'yes' if identical else 'NO'}"
    )
    print("  slowest stages (all cores / one job):")
    for stage in sorted(stages, key=stages.get, reverse=True)[:8]:
        print(f"    {stage:32s} {stages[stage]:6.1f} s  {serial_stages.get(stage, 0):6.1f} s")
    return 0 if identical else 1


def _timed_repro(clone: Path, env: dict[str, str]) -> tuple[float | None, dict[str, float]]:
    """``dvc repro`` in ``clone``: total seconds (None if it failed) and seconds per stage."""
    import subprocess
    import sys

    from pipeline.checkout import dvc_environment

    start = time.perf_counter()
    run = subprocess.Popen(
        [sys.executable, "-m", "dvc", "repro"],
        cwd=clone,
        env=dvc_environment(**env),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    starts, tail = [], []
    for line in run.stdout:
        tail = [*tail[-40:], line]
        if line.startswith("Running stage '"):
            starts.append((line.split("'")[1], time.perf_counter()))
    run.wait()
    end = time.perf_counter()
    if run.returncode != 0:
        print("".join(tail))
        return None, {}
    ends = [t for _, t in starts[1:]] + [end]
    return end - start, {name: e - t for (name, t), e in zip(starts, ends, strict=True)}


def bench_charts(repeats: int = 3) -> int:
    """KM training for N = 8 and compositing 1 M pairs per model, vs naive per-query KM."""
    import numpy as np
    from scipy.optimize import least_squares

    from pipeline.pigment.km import layer_reflectance
    from pipeline.pigment.models import Chart, _km_arrays, fit, predict
    from pipeline.pigment.paints import THICKNESS, d65_weights, read_paints, synthetic_chart

    paints = read_paints()
    weights = d65_weights(paints.wavelengths_nm)
    table = synthetic_chart(paints, 8, THICKNESS["thin"], 1, weights)
    chart = Chart(table.B, table.C, table.S)
    t_train = _median_seconds(lambda: fit(chart, "km", weights=weights), repeats)
    models = {
        m: fit(chart, m, **({"weights": weights} if m == "km" else {}))
        for m in ("alpha", "rbf", "km")
    }
    rng = np.random.default_rng(0)
    pick = rng.integers(0, 8, (1_000_000, 2))
    mix = rng.uniform(0.2, 0.8, (1_000_000, 1))
    fg = table.B[pick[:, 0]] * mix + table.B[pick[:, 1]] * (1 - mix)
    bg = table.B[pick[:, 1]]
    print(f"charts bench: thin synthetic chart, N = 8, median of {repeats}")
    print(f"  KM training (4 restarts): {t_train:.1f} s (goal <= 60)")
    for method, model in models.items():
        kwargs = {"refine": False} if method == "km" else {}
        start = time.perf_counter()
        predict(model, fg[:30000], bg[:30000], **kwargs)  # KM builds its Lab -> m table here
        warm = time.perf_counter() - start
        seconds = _median_seconds(lambda m=model, k=kwargs: predict(m, fg, bg, **k), repeats)
        print(
            f"  composite 1 M pairs with {method:5s}: {seconds:.2f} s"
            + (
                f" (goal <= 1; table built once per model in {warm:.2f} s)"
                if method == "km"
                else ""
            )
        )
    log_s, log_a, _, xi, bands = _km_arrays(models["km"])

    def naive(q_f: np.ndarray) -> None:
        def residual(m):
            A, S = m @ np.exp(log_a), m @ np.exp(log_s)
            return bands.Lab(layer_reflectance(A, S, 1.0, xi)) - q_f

        least_squares(residual, np.full(log_s.shape[0], 1 / 3), bounds=(0, 1))

    sample = fg[:200]
    t_naive = _median_seconds(lambda: [naive(q) for q in sample], 1) / len(sample) * 2
    t_km = _median_seconds(lambda: predict(models["km"], fg, bg, refine=False), 1) / len(fg)
    print(
        f"  naive per-query KM (two least-squares solves per pair): {t_naive * 1e3:.2f} ms/pair "
        f"-> {t_naive * 1e6:.0f} s per 1 M; ours {t_km * 1e6:.2f} us/pair "
        f"({t_naive / t_km:.0f}x)"
    )
    return 0


def bench_runtime(repeats: int = 5) -> int:
    """One 1000-px stroke synthesised and composited on a 1000×1000 canvas; load + first stroke.

    Baseline in the same run: the longest exemplar stretched along the whole path (no
    matching, the same query and warp, no compositing). The canvas is made once, outside the
    timing (an app paints on the canvas it has); load + first stroke includes making it.
    """
    import numpy as np

    from pipeline.library import LibraryError, latest_release, load
    from pipeline.runtime import Brush, Canvas, Interaction
    from pipeline.runtime.matching import Match
    from pipeline.runtime.query import make_query, query_pixels

    try:
        release = latest_release("dry_brush")
    except LibraryError as exc:
        print(f"{exc}")
        return 2
    t = np.linspace(0.0, 1.0, 400)
    points = np.stack([50 + 900 * t, 500 + 200 * np.sin(2.2 * np.pi * t) * t], axis=1)
    length = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
    pressure = 0.4 + 0.6 * np.sin(np.pi * t)
    brush = Brush(load(release))

    canvas = Canvas(1000, 1000)  # painted on again and again: the canvas exists already

    def ours():
        canvas.paint(brush.stroke(points, pressure, width=60, color="#803020"))

    longest = int(np.argmax([len(e.samples.x) for e in brush.exemplars]))
    n_longest = len(brush.exemplars[longest].samples.x)

    def naive():
        query = make_query(points, pressure, 60.0, brush.spacing)
        n = len(query)
        picks = np.round(np.linspace(0, n_longest - 1, n)).astype(int)
        match = Match(picks, np.full(n, longest), picks, ((0, n - 1),), 0.0)
        pixels = query_pixels(query, None)
        brush._warp(query, match, pixels)

    def first_stroke():
        b = Brush(load(release))
        Canvas(1000, 1000).paint(b.stroke(points, pressure, width=60, color="#803020"))

    t_ours = _median_seconds(ours, repeats)
    t_naive = _median_seconds(naive, repeats)
    t_first = _median_seconds(first_stroke, max(3, repeats // 2))
    print(f"runtime (median of {repeats}), a {length:.0f}-px stroke on a 1000×1000 canvas:")
    print(
        f"  synthesise + composite: {t_ours * 1e3:.0f} ms (goal ≤ 100 ms); one exemplar "
        f"stretched along the path: {t_naive * 1e3:.0f} ms ({t_ours / t_naive:.1f}x of it)"
    )
    print(
        f"  library load + index + first stroke: {t_first * 1e3:.0f} ms "
        f"({t_first / t_ours:.1f}x of a stroke with the library loaded)"
    )
    try:
        smear_release = latest_release("smear")
    except LibraryError as exc:
        print(f"  {exc}: smear not measured")
        return 0
    smear = Interaction(load(smear_release))
    painted = Canvas(1000, 1000)
    for x in (250, 500, 750):  # three bars the stroke crosses
        painted.paint(brush.stroke([[x, 80], [x, 920]], width=70, color="#2040c0"))
    stroke = brush.stroke(points, pressure, width=60, color="#803020")

    def over(smear_with) -> float:
        """Median seconds of the paint call alone, each on a fresh copy of the bars."""
        return _median_seconds(
            lambda canvas: canvas.paint(stroke, smear=smear_with),
            repeats,
            setup=lambda: copy.deepcopy(painted),
        )

    t_plain, t_smear = over(None), over(smear)
    print(
        f"  compositing that stroke over three painted bars: plain {t_plain * 1e3:.0f} ms, "
        f"smeared {t_smear * 1e3:.0f} ms (+{(t_smear - t_plain) * 1e3:.0f} ms for the "
        f"crossings and warped operators)"
    )
    return 0


def bench_interactions(repeats: int = 3) -> int:
    """Seconds per smear pair and per smudge pair (registration included), with baselines.

    Smear baseline: vectorising the pair's foreground alone (what any exemplar costs), so
    the ratio is the price of the interaction itself. Smudge: our registration (SIFT +
    pycolmap LO-RANSAC) beside OpenCV's plain RANSAC ``findHomography`` on the same matches.
    """
    import json

    import cv2
    import numpy as np

    from pipeline.decode.raw_input import read_linear
    from pipeline.geometry import apply_homography
    from pipeline.image_io import read_image
    from pipeline.interactions.exemplar import lightness_of
    from pipeline.interactions.registration import estimate_homography, grey8, matched_points
    from pipeline.interactions.separate import separate
    from pipeline.interactions.smudge import extract_smudges, smudge_exemplar
    from pipeline.interactions.stage import extract_smear, pair_cells
    from pipeline.vectorize.stage import vectorize_exemplar

    params = load_params("vectorize")
    inset = float(load_params("mask")["cell_inset_mm"])
    ppm = float(load_params("decode")["px_per_mm"])
    smudge_params = {**params, **load_params("interactions"), "px_per_mm": ppm}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        smear_dng = simulate_capture(root, kind="smear", seed=31, pairs_painted=4)
        before = simulate_capture(root, kind="smudge", seed=8, pairs_painted=4)
        after = simulate_capture(
            root, kind="smudge", seed=8, smudge_state="after", pose_seed=1008, exposure=0.7,
            pairs_painted=4,
        )  # fmt: skip
        decoded = {}
        for dng in (smear_dng, before):
            write_decoded(decode_capture(dng, load_params("decode")), root / "decoded")
            decoded[dng] = root / "decoded" / f"{dng.stem}.exr"
        image, _ = read_image(decoded[smear_dng])
        meta = json.loads(decoded[smear_dng].with_suffix(".json").read_text())
        cells = list(pair_cells(image, meta, inset, "bench"))[:4]
        ours, alone = [], []
        for _, _, rgb, ink in cells:
            ours.append(_median_seconds(lambda r=rgb, i=ink: extract_smear(r, i, params, "b"), 1))
            sep = separate(rgb, ink, int(params["min_piece_px"]))
            light, amount = lightness_of(rgb), np.clip(sep.amount, 0, 1)
            alone.append(
                _median_seconds(
                    lambda s=sep, L=light, a=amount: vectorize_exemplar(
                        L, a, s.foreground, None, params, "b"
                    ),
                    1,
                )
            )
        smear, base = statistics.median(ours), statistics.median(alone)
        print(f"interactions bench: 4 pairs per sheet, px_per_mm {ppm:g}")
        print(
            f"  smear: {smear:.2f} s per pair (median); vectorising its foreground alone "
            f"{base:.2f} s -> {smear / base:.1f}x"
        )
        meta_b = json.loads(decoded[before].with_suffix(".json").read_text())
        t_reg = _median_seconds(lambda: extract_smudges(before, after, meta_b, ppm, inset), repeats)
        _, cell_crops = extract_smudges(before, after, meta_b, ppm, inset)
        t_cells = [
            _median_seconds(lambda b=b, a=a: smudge_exemplar(b, a, smudge_params, "b"), 1)
            for _, _, b, a in cell_crops[:4]
        ]
        per_cell = statistics.median(t_cells)
        print(
            f"  smudge: registration and rectification {t_reg:.2f} s per photo pair, "
            f"{per_cell:.2f} s per cell -> {per_cell + t_reg / 4:.2f} s per pair at 4 pairs "
            f"a sheet ({per_cell + t_reg / 12:.2f} s at 12)"
        )
        g1, g2 = grey8(read_linear(before).rgb), grey8(read_linear(after).rgb)
        p1, p2 = matched_points(g1, g2)
        t_match = _median_seconds(lambda: matched_points(g1, g2), repeats)
        t_ours = _median_seconds(lambda: estimate_homography(p1, p2), repeats)
        t_cv = _median_seconds(
            lambda: cv2.findHomography(p1, p2, cv2.RANSAC, 1.5, maxIters=10000), repeats
        )
        ours_H = estimate_homography(p1, p2).H
        cv_H, _ = cv2.findHomography(p1, p2, cv2.RANSAC, 1.5, maxIters=10000)
        h, w = g1.shape
        corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float64)
        gap = np.linalg.norm(
            apply_homography(ours_H, corners) - apply_homography(cv_H / cv_H[2, 2], corners),
            axis=1,
        ).max()
        print(
            f"  homography from {len(p1)} SIFT matches ({t_match:.2f} s to match): pycolmap "
            f"LO-RANSAC {t_ours * 1e3:.1f} ms vs OpenCV RANSAC {t_cv * 1e3:.1f} ms "
            f"({t_ours / max(t_cv, 1e-9):.1f}x); corner gap between them {gap:.2f} px"
        )
    return 0


def _bench_masks(root: Path, count: int) -> list[str]:
    """``count`` 512 × 512 exemplars of :func:`_bench_exemplar` as a mask folder's library,
    written by the mask stage's own writer."""
    import numpy as np

    from pipeline.masking.stage import MaskedExemplar, write_exemplar

    ids = []
    for k in range(count):
        lightness_L, alpha, mask, _ = _bench_exemplar(seed=5 + k)
        exemplar = MaskedExemplar(
            f"e{k:02d}",
            rgb=np.full((*mask.shape, 3), 0.05, np.float32),
            alpha=alpha,
            lightness_L=lightness_L,
            mask=mask,
            record={"size_px": list(mask.shape[::-1])},
        )
        (root / "bench").mkdir(parents=True, exist_ok=True)
        ids.append(write_exemplar(root / "bench", exemplar).name)
    return ids


def bench_annotation(repeats: int = 6) -> int:
    """Annotation server round trips on 512 × 512 exemplars against the solve inside them.

    A real ``python -m pipeline serve`` on a loopback port: per exemplar a cold proposal,
    then ``repeats`` spine requests with moved end points and ``2 × repeats`` saves. The
    baseline is the spine solve each response reports having taken, so the ratio is what
    HTTP, JSON and the server add. Goals (issue 7): p95 of a proposal ≤ 300 ms, of a save
    ≤ 100 ms.
    """
    import http.client
    import socket
    import subprocess
    import sys

    import numpy as np

    def request(conn, method: str, url: str, body: dict | None = None) -> tuple[float, dict]:
        began = time.perf_counter()
        conn.request(method, url, json.dumps(body) if body else None,
                     {"Content-Type": "application/json"})  # fmt: skip
        response = conn.getresponse()
        payload = json.loads(response.read())
        if response.status != 200:
            raise RuntimeError(f"{method} {url}: {response.status} {payload}")
        return time.perf_counter() - began, payload

    with tempfile.TemporaryDirectory() as tmp:
        ids = _bench_masks(Path(tmp) / "masks", 4)
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        server = subprocess.Popen(
            [sys.executable, "-m", "pipeline", "serve", "--masks", f"{tmp}/masks",
             "--annotations", f"{tmp}/annotations", "--port", str(port)],
            stderr=subprocess.DEVNULL,
        )  # fmt: skip
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
        try:
            for _ in range(300):
                try:
                    request(conn, "GET", "/api/libraries")
                    break
                except (ConnectionError, http.client.HTTPException):
                    conn.close()
                    time.sleep(0.1)
            rounds, solves, saves, colds = [], [], [], []
            for i in ids:
                base = f"/api/libraries/bench/exemplars/{i}"
                t_cold, auto = request(conn, "GET", f"{base}/proposal")
                colds.append(t_cold)
                start, end = np.array(auto["start"]), np.array(auto["end"])
                for k in range(repeats):
                    shift = (k - (repeats - 1) / 2) * (end - start) / 60.0
                    body = {"start": (start + shift).tolist(), "end": (end - shift).tolist()}
                    t, answer = request(conn, "POST", f"{base}/spine", body)
                    rounds.append(t)
                    solves.append(answer["seconds"])
                revision = 0
                for k in range(2 * repeats):
                    body = {"exemplar_id": i, "library": "bench", "revision": revision,
                            "comment": f"save {k}", "status": "accepted",
                            "start": auto["start"], "end": auto["end"]}  # fmt: skip
                    t, answer = request(conn, "PUT", f"{base}/annotation", body)
                    saves.append(t)
                    revision = answer["annotation"]["revision"]
        finally:
            conn.close()
            server.terminate()
            server.wait(timeout=30)

    def ms(x: list[float], q: float) -> float:
        return 1000 * float(np.percentile(x, q))

    print(f"annotation bench: {len(ids)} exemplars of 512 x 512 through a real server")
    print(f"  cold proposal (edge tangent flow + solve): median {ms(colds, 50):.0f} ms")
    print(f"  spine proposal round trip: median {ms(rounds, 50):.0f} ms, "
          f"p95 {ms(rounds, 95):.0f} ms (goal p95 <= 300), n={len(rounds)}")  # fmt: skip
    print(f"  baseline, the solve inside it: median {ms(solves, 50):.0f} ms, "
          f"p95 {ms(solves, 95):.0f} ms")  # fmt: skip
    print(f"  ratio round trip / solve (medians): {np.median(rounds) / np.median(solves):.2f}")
    print(f"  save round trip: median {ms(saves, 50):.1f} ms, p95 {ms(saves, 95):.1f} ms "
          f"(goal p95 <= 100), n={len(saves)}")  # fmt: skip
    return 0


BENCHMARKS: dict[str, Callable[..., int]] = {
    "annotation": bench_annotation,
    "interactions": bench_interactions,
    "charts": bench_charts,
    "decode": bench_decode,
    "mask": bench_mask,
    "vectorize": bench_vectorize,
    "library": bench_library,
    "runtime": bench_runtime,
}
