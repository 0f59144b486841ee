"""``python -m pipeline <command>``: the stage commands. They do I/O, progress and errors only.

Commands: ``sheet``, ``protocols``, ``simulate``, ``sample``, ``decode``, ``eval``,
``bench``, ``demo-summary``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

from pipeline.atomic import is_hidden
from pipeline.errors import InputError

BENCH_STAGES = (
    "annotation",
    "charts",
    "decode",
    "interactions",
    "library",
    "mask",
    "runtime",
    "vectorize",
)
"""The stages ``bench`` measures (the keys of :data:`pipeline.bench.BENCHMARKS`)."""


def _cmd_sheet(args: argparse.Namespace) -> int:
    from pipeline.capture.printing import write_sheet

    pdf, png = write_sheet(args.paper, args.layout, args.out)
    print(f"wrote {pdf} and {png} — print at 100 % (actual size)")
    return 0


def _cmd_protocols(args: argparse.Namespace) -> int:
    from pipeline.simulate.protocols import write_protocols

    for path in write_protocols(args.out):
        print(f"wrote {path}")
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    from pipeline.pigment.paints import read_paints
    from pipeline.simulate.capture import ChartRequest, simulate_capture

    chart = None
    if args.kind == "chart":
        glare = tuple(int(v) for v in args.glare_cell.split(",")) if args.glare_cell else None
        chart = ChartRequest(
            read_paints(args.paints),
            args.chart_n,
            args.chart_thickness,
            args.chart_seed,
            glare,
            args.glare_sigma,
            tuple(
                tuple(int(v) for v in cell.split(","))
                for cell in (args.missing_cells.split(";") if args.missing_cells else [])
            ),
        )
    try:
        path = simulate_capture(
            args.out,
            kind=args.kind,
            medium=args.medium,
            seed=args.seed,
            illuminant=args.illuminant,
            camera=args.camera,
            paper=args.paper,
            tilt_max_deg=args.tilt_max,
            colorchecker=not args.no_colorchecker,
            truth_px_per_mm=args.truth_px_per_mm,
            chart=chart,
            smear_paints=tuple(args.smear_paints.split(",")),
            smudge_state=args.smudge_state,
            paper_colour=args.paper_colour,
            pose_seed=args.pose_seed,
            exposure=args.exposure,
            pairs_painted=args.pairs,
        )
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(path)
    return 0


def _simulate(request: dict) -> Path:
    """One capture of the sample session (module level, so a worker process can run it)."""
    from pipeline.simulate.capture import simulate_capture

    return simulate_capture(**request)


def _cmd_sample(args: argparse.Namespace) -> int:
    from pipeline.parallel import ordered_map
    from pipeline.params import load_params
    from pipeline.simulate.capture import EXPOSURE, ChartRequest

    params = load_params("sample")
    out = Path(args.out)
    if out.exists():
        shutil.rmtree(out)
    common = {
        "out_dir": out,
        "illuminant": params["illuminant"],
        "camera": params["camera"],
        "tilt_max_deg": float(params["tilt_max_deg"]),
        "truth_px_per_mm": float(load_params("decode")["px_per_mm"]),
    }
    seed = int(params["seed"])
    requests = []
    for medium in params["media"]:
        requests.append({**common, "kind": "shape", "medium": medium, "seed": seed})
        seed += 1
    for _ in range(int(params.get("decorative_sheets", 0))):
        requests.append({**common, "kind": "decorative", "medium": "ink", "seed": seed})
        seed += 1
    if params.get("charts"):
        from pipeline.pigment.paints import read_paints

        paints = read_paints(params.get("paints"))
        n = int(load_params("charts")["n"])
        for thickness in params["charts"]:
            chart = ChartRequest(paints, n, thickness, chart_seed=seed)
            requests.append({**common, "kind": "chart", "seed": seed, "chart": chart})
            seed += 1
    pairs = [("smear", "before")] * int(params.get("smear_sheets", 0))
    pairs += [("smudge", "before"), ("smudge", "after")] * int(params.get("smudge_sheets", 0))
    for kind, state in pairs:
        sheet_seed = seed - (state == "after")  # the after shot: the same sheet
        requests.append(
            {
                **common,
                "kind": kind,
                "seed": sheet_seed,
                "smudge_state": state,
                # The camera moves between the smudge's before and after shots.
                "pose_seed": sheet_seed + 1000 if state == "after" else None,
                "exposure": 0.7 if state == "after" else EXPOSURE,
                "pairs_painted": int(params["pairs_per_sheet"]),
            }
        )
        seed += 1
    for _ in ordered_map(_simulate, requests, desc="sample", unit="capture"):
        pass
    print(f"sample session in {out}")
    return 0


def _cmd_decode(args: argparse.Namespace) -> int:
    from pipeline.decode.raw_input import NOTE_SUFFIXES
    from pipeline.decode.stage import run_decode
    from pipeline.params import load_params

    inputs: list[Path] = []
    for item in args.inputs:
        path = Path(item)
        if path.is_dir():
            # A session folder may carry the simulator's truth and its own notes (a README,
            # a licence): neither is a capture.
            found = sorted(
                p
                for p in path.iterdir()
                if p.is_file()
                and not is_hidden(p)
                and ".truth" not in p.name
                and p.suffix.lower() not in NOTE_SUFFIXES
            )
            if not found:
                raise InputError(path, "holds no captures", "copy the RAW or image files into it")
            inputs += found
        else:
            inputs.append(path)
    params = dict(load_params("decode"))
    capture, scan_dpi = args.capture, args.scan_dpi
    if args.session is not None:
        sessions = load_params("sessions")
        if args.session not in sessions:
            raise InputError("params.yaml", f"no session {args.session!r}", "add it: session add")
        capture = sessions[args.session].get("capture", capture)
        scan_dpi = sessions[args.session].get("scan_dpi", scan_dpi)
    if scan_dpi is not None:
        if not 50 <= float(scan_dpi) <= 10000:
            raise InputError("--scan-dpi", f"{scan_dpi} dpi", "give the scanner's dpi (50-10000)")
        params["scan_dpi"] = float(scan_dpi)
    no_sheet = args.no_sheet or capture == "scan"
    return run_decode(inputs, Path(args.out), params, no_sheet=no_sheet)


def _inputs(items: list[str], suffix: str) -> list[Path]:
    """Files named on the command line, folders expanded to their ``*suffix`` files."""
    paths: list[Path] = []
    for item in items:
        path = Path(item)
        if any(c in item for c in "*?[") and not path.exists():
            raise InputError(
                path,
                "no file matches this pattern",
                "check the session and the captures prefix of the library in params.yaml",
            )
        if path.is_dir():
            # Dot-files are temporaries of a writer that was stopped, or not the user's.
            found = sorted(p for p in path.glob(f"*{suffix}") if not is_hidden(p))
            if not found:
                raise InputError(path, f"holds no {suffix} files", "check the folder")
            paths += found
        else:
            paths.append(path)
    return paths


def _cmd_mask(args: argparse.Namespace) -> int:
    from pipeline.masking.stage import run_mask
    from pipeline.params import load_params

    return run_mask(
        _inputs(args.inputs, ".exr"),
        Path(args.out),
        load_params("mask"),
        matte=args.matte,
        px_per_mm=args.px_per_mm,
    )


def _cmd_vectorize(args: argparse.Namespace) -> int:
    from pipeline.params import load_params
    from pipeline.vectorize.stage import run_vectorize

    return run_vectorize(
        Path(args.mask_dir), Path(args.out), load_params("vectorize"), args.annotations
    )


def _cmd_serve(args: argparse.Namespace) -> int:
    from pipeline.annotation.server import serve
    from pipeline.params import load_params

    token = args.token or os.environ.get("PIPELINE_UI_TOKEN")
    return serve(
        args.masks, args.annotations, load_params("vectorize"), args.host, args.port, token
    )


def _cmd_charts(args: argparse.Namespace) -> int:
    from pipeline.charts.stage import run_charts

    inputs = _inputs([str(p) for p in args.inputs], ".exr")
    if args.params:
        from pipeline.params import load_params

        params = load_params("charts")
        args.n, args.paints, names = int(params["n"]), Path(params["paints"]), params["primaries"]
    else:
        names = args.primaries.split(",") if args.primaries else None
    paints = None
    if args.paints is not None:
        from pipeline.pigment.paints import PRIMARIES, read_paints, select_paints

        paints = select_paints(read_paints(args.paints), names or PRIMARIES, args.paints)
    return run_charts(inputs, args.out, args.grid, args.n, paints)


def _cmd_render(args: argparse.Namespace) -> int:
    from pipeline.library import LibraryError, latest_release, load
    from pipeline.runtime.render import demo_picture, read_path_file, render_paths

    try:
        if args.demo:
            names = ["dry_brush", "watercolour"]
            if Path("processed/libraries/real_dry_brush").is_dir():  # the real scan's library
                names.append("real_dry_brush")
            brushes = {name: load(latest_release(name)) for name in names}
            pigment = load(latest_release("acrylic_thin"))
            smear, smudge = (load(latest_release(name)) for name in ("smear", "smudge"))
            canvas = demo_picture(brushes, pigment, smear, smudge)
            out = args.demo
        else:
            if not (args.library and args.path and args.out):
                print(
                    "error: render needs --library, --path and --out (or --demo OUT)",
                    file=sys.stderr,
                )
                return 2
            canvas = render_paths(load(args.library), read_path_file(args.path))
            out = args.out
    except (ValueError, LibraryError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    canvas.save(out)
    print(f"rendered {out}")
    return 0


def _cmd_interactions(args: argparse.Namespace) -> int:
    from pipeline.interactions.stage import run_interactions
    from pipeline.params import load_params

    inputs = _inputs([str(p) for p in args.inputs], ".exr")
    inset = float(load_params("mask")["cell_inset_mm"])
    return run_interactions(inputs, args.out, load_params("vectorize"), inset)


def _cmd_smudges(args: argparse.Namespace) -> int:
    from pipeline.interactions.smudge import run_smudges
    from pipeline.params import load_params

    befores = None
    if len(args.inputs) == 1 and args.inputs[0].is_dir():
        befores = _inputs([str(args.inputs[0])], "-before.dng")
    elif all(p.name.endswith("-before.dng") for p in args.inputs):
        befores = args.inputs
    if befores is not None:
        pairs = [(b, b.with_name(b.name.replace("-before.dng", "-after.dng"))) for b in befores]
    elif len(args.inputs) % 2 == 0:
        pairs = list(zip(args.inputs[::2], args.inputs[1::2], strict=True))
    else:
        print(
            "error: give BEFORE AFTER pairs of photos, or one folder of *-before/-after",
            file=sys.stderr,
        )
        return 2
    params = {
        **load_params("vectorize"),
        **load_params("interactions"),
        "px_per_mm": float(load_params("decode")["px_per_mm"]),
        "cell_inset_mm": float(load_params("mask")["cell_inset_mm"]),
    }
    return run_smudges(pairs, args.decoded, args.out, params)


def _cmd_precompute(args: argparse.Namespace) -> int:
    from pipeline.params import load_params
    from pipeline.precompute.stage import run_precompute

    library = load_params("libraries").get(args.library, {}) if args.library else {}
    return run_precompute(
        Path(args.mask_dir),
        Path(args.vector_dir),
        Path(args.out),
        load_params("precompute"),
        sdf=args.sdf or bool(library.get("sdf", False)),
    )


def _cmd_session(args: argparse.Namespace) -> int:
    from pipeline.session import add_session

    folder = add_session(
        args.name, [Path(s) for s in args.sources], args.capture, scan_dpi=args.scan_dpi
    )
    print(f"added session {args.name}: {len(list(folder.iterdir()))} captures in {folder}")
    print("next: pipeline library add NAME --session " + args.name + " --kind shape")
    return 0


def _cmd_library(args: argparse.Namespace) -> int:
    from pipeline.session import add_library

    entry = {
        "session": args.session,
        "captures": args.captures,
        "matte": args.matte,
        "kind": args.kind,
        "version": args.version,
        "sdf": args.sdf,
    }
    add_library(args.name, entry)
    print(f"added library {args.name} (params.yaml: libraries.{args.name})")
    print(f"next: dvc repro release@{args.name}")
    return 0


def _cmd_release(args: argparse.Namespace) -> int:
    from pipeline.params import load_params
    from pipeline.release.assemble import assemble_library

    sections = {"smear": "smears", "smudge": "smudges", "pigment": "pigments"}
    entry, kind = load_params("libraries").get(args.name, {}), args.kind
    for section_kind, section in sections.items():
        if args.name in load_params(section):
            entry, kind = load_params(section)[args.name], kind or section_kind
    kind = kind or entry.get("kind", "shape")
    if kind in ("smear", "smudge"):
        from pipeline.release.interaction import assemble_interaction_library

        stage = Path("processed", "interactions" if kind == "smear" else "smudges", args.name)
        params = {
            "library": entry,
            **{s: load_params(s) for s in ("decode", "mask", "vectorize", "interactions")},
        }
        target = assemble_interaction_library(
            args.name, args.version, kind, args.stage_dir or stage, params, Path(args.out)
        )
        return _published(target, args)
    if kind == "pigment":
        from pipeline.release.pigment import assemble_pigment_library

        chart = args.chart or _one_chart(args.name)
        # Where the paints file lies is no part of the library (the chart, a hashed source,
        # carries what the paints did to its colours): the record stays machine-independent.
        charts = {k: v for k, v in load_params("charts").items() if k != "paints"}
        params = {"library": entry, "charts": charts}
        target = assemble_pigment_library(args.name, args.version, chart, params, Path(args.out))
        return _published(target, args)
    stages = {s: Path("processed", s, args.name) for s in ("mask", "vectorize", "precompute")}
    params = {
        "library": entry,
        **{s: load_params(s) for s in ("decode", "mask", "vectorize", "precompute")},
    }
    target = assemble_library(args.name, args.version, kind, stages, params, Path(args.out))
    return _published(target, args)


def _one_chart(name: str) -> Path:
    """The one ``processed/charts/<name>/*/chart.json`` a pigment library is built from."""
    found = sorted(Path("processed/charts", name).glob("*/chart.json"))
    if len(found) != 1:
        raise InputError(
            f"processed/charts/{name}",
            f"{len(found)} charts match (a pigment library is fitted on one)",
            "pass --chart PATH/chart.json, or run dvc repro first",
        )
    return found[0]


def _published(target: Path, args: argparse.Namespace) -> int:
    """Print where a release went and how to publish it (or publish it with --tag)."""
    import subprocess

    from pipeline.release.assemble import release_commands

    print(f"released {target}")
    commands = release_commands(args.name, args.version)
    for command in commands:
        if args.tag:
            subprocess.run(command, check=True)
        else:
            print("to publish: " + " ".join(command))
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    if args.stage == "charts":
        return _eval_charts(args)
    if args.stage == "runtime":
        return _eval_runtime(args)
    from pipeline.evaluation.decode_eval import evaluate_decode

    if args.truth is None or args.decoded is None:
        print("error: eval decode needs --truth DIR and --decoded DIR", file=sys.stderr)
        return 2
    try:
        result = evaluate_decode(args.truth, args.decoded)
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result, indent=2, sort_keys=True))
    else:
        for key, value in result.items():
            if key != "captures":
                print(f"{key:32s} {value}")
    return 0


def _eval_charts(args: argparse.Namespace) -> int:
    from pipeline.evaluation.chart_eval import evaluate_charts, table_5_1
    from pipeline.params import load_params
    from pipeline.pigment.paints import read_paints

    read_paints(args.paints)  # a clear error when missing
    k = int(load_params("charts")["k"]) if args.k is None else args.k
    result = evaluate_charts(args.paints, n=args.n, seeds=tuple(args.seeds), k=k)
    if args.json:
        print(json.dumps(result, indent=2, sort_keys=True))
    else:
        print(f"hold-one-out ΔE76, N = {args.n}, K = {k}, chart seeds {args.seeds} (mean):")
        print(table_5_1(result))
    return 0


def _eval_runtime(args: argparse.Namespace) -> int:
    from pipeline.evaluation.runtime_eval import evaluate_library, report_line
    from pipeline.library import latest_release, load
    from pipeline.runtime.brush import STROKE_KINDS

    if args.library:
        libraries = [load(path) for path in args.library]
    else:
        names = sorted(p.name for p in Path("processed/libraries").glob("*") if p.is_dir())
        libraries = [load(latest_release(name)) for name in names]
        libraries = [lib for lib in libraries if lib.kind in STROKE_KINDS]
        if not libraries:
            raise InputError("processed/libraries", "no stroke library released", "run ./run demo")
    results = []
    for library in libraries:
        if library.kind not in STROKE_KINDS:
            raise InputError(
                library.path,
                f"a {library.kind!r} library paints no strokes",
                f"give --library a library of kind {' or '.join(STROKE_KINDS)}",
            )
        results.append(evaluate_library(library, progress=not args.json))
        if not args.json:
            print(report_line(results[-1]), flush=True)
    if args.json:
        print(json.dumps(results, indent=2, sort_keys=True))
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from pipeline.bench import BENCHMARKS

    return BENCHMARKS[args.stage](repeats=args.repeats)


def _cmd_demo_summary(args: argparse.Namespace) -> int:
    print("\n== demo outputs")
    print(f"sample session (simulated DNGs + truth): {Path('raw/sample').resolve()}")
    for decoded in sorted(p for p in Path("processed/decode").iterdir() if p.is_dir()):
        for exr in sorted(decoded.glob("*.exr")):
            print(f"decoded: {exr}  (preview {exr.with_suffix('.preview.png')})")
        print(
            f"contact sheet of session {decoded.name}: {(decoded / 'contact_sheet.png').resolve()}"
        )
    for stage in ("mask", "vectorize", "interactions", "smudges"):
        for sheet in sorted(Path("processed", stage).glob("*/contact_sheet.png")):
            count = len(list(sheet.parent.glob("*/")))
            print(
                f"{stage} {sheet.parent.name}: {count} exemplars, contact sheet {sheet.resolve()}"
            )
    for manifest in sorted(Path("processed/libraries").glob("*/*/library.json")):
        record = json.loads(manifest.read_text())
        print(
            f"released library {record['name']} {record['version']} ({record['kind']}, "
            f"{len(record['exemplars'])} exemplars): {manifest.parent.resolve()}"
        )
        if "preview_strokes.png" in record["files"]:
            print(f"  what it paints: {(manifest.parent / 'preview_strokes.png').resolve()}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every command."""
    from pipeline.capture.sheet import LAYOUTS, PAPERS_MM

    parser = argparse.ArgumentParser(
        prog="python -m pipeline", description="Exemplar library pipeline for data-driven painting."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("sheet", help="write the printable capture sheet (PDF + 300-dpi PNG)")
    p.add_argument("--paper", choices=list(PAPERS_MM), default="a4")
    p.add_argument("--layout", choices=list(LAYOUTS), default="shapes")
    p.add_argument("--out", type=Path, default=Path("capture_protocols"))
    p.set_defaults(func=_cmd_sheet)

    p = sub.add_parser("protocols", help="write the capture protocol pages with pictures")
    p.add_argument("--out", type=Path, default=Path("capture_protocols"))
    p.set_defaults(func=_cmd_protocols)

    p = sub.add_parser("simulate", help="simulate one photographed capture sheet (DNG + truth)")
    p.add_argument("--kind", default="shape")
    p.add_argument("--medium", default="dry_brush")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--illuminant",
        default="D65",
        help="colour-science illuminant (D65, A, FL2, FL11...) or 'Planckian T K' (a black body)",
    )
    p.add_argument(
        "--camera",
        default="Nikon 5100 (NPL)",
        help="a name in colour.MSDS_CAMERA_SENSITIVITIES, or 'CIE 1931 colorimeter' (an "
        "ideal colorimetric camera); unique prefix accepted",
    )
    p.add_argument("--paper", choices=list(PAPERS_MM), default="a4")
    p.add_argument("--paper-colour", default="bright", help="the sheet's paper: bright, cream")
    p.add_argument("--tilt-max", type=float, default=25.0, help="largest camera tilt, degrees")
    p.add_argument("--no-colorchecker", action="store_true")
    p.add_argument("--truth-px-per-mm", type=float, default=10.0)
    p.add_argument(
        "--paints", help="chart: measured K/S of the paints (default: the shipped Golden table)"
    )
    p.add_argument("--chart-n", type=int, default=8, help="chart: base paints")
    p.add_argument("--chart-thickness", choices=["thin", "thick"], default="thin")
    p.add_argument("--chart-seed", type=int, default=1, help="chart: seeds the paint mixtures")
    p.add_argument("--glare-cell", help="chart: ROW,COL of a cell to clip with glare")
    p.add_argument("--glare-sigma", type=float, default=1.2, help="chart: glare size, mm")
    p.add_argument("--missing-cells", help="chart: ROW,COL;ROW,COL of cells left unpainted")
    p.add_argument("--smear-paints", default="red,blue", help="smear: FOREGROUND,BACKGROUND")
    p.add_argument("--smudge-state", choices=["before", "after"], default="before")
    p.add_argument("--pose-seed", type=int, help="another camera pose for the same sheet")
    p.add_argument("--exposure", type=float, default=0.85, help="share of the sensor's range")
    p.add_argument(
        "--pairs", type=int, help="smear / smudge: paint only the first N cells (default all)"
    )
    p.add_argument("--out", type=Path, required=True)
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("sample", help="generate the sample session (params.yaml: sample)")
    p.add_argument("--out", type=Path, default=Path("raw/sample"))
    p.set_defaults(func=_cmd_sample)

    p = sub.add_parser("decode", help="decode captures to rectified linear EXR")
    p.add_argument("inputs", nargs="+", help="capture files or folders")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument(
        "--no-sheet",
        action="store_true",
        help="no rectification (a ColorChecker photo, a flatbed scan)",
    )
    p.add_argument(
        "--capture",
        choices=["sheet", "scan"],
        default="sheet",
        help="how the session was captured (params.yaml: sessions): scan = --no-sheet",
    )
    p.add_argument(
        "--scan-dpi",
        type=float,
        help="a scan's resolution when its file declares none (a scale bar on the sheet "
        "overrides both)",
    )
    p.add_argument(
        "--session",
        help="take --capture and --scan-dpi from params.yaml: sessions.NAME",
    )
    p.set_defaults(func=_cmd_decode)

    p = sub.add_parser("mask", help="alpha mattes and masks, one folder per exemplar")
    p.add_argument("inputs", nargs="+", help="decoded captures (.exr) or folders of them")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument(
        "--matte",
        choices=["opaque", "glaze"],
        default="opaque",
        help="opaque paint or charcoal (default), or a transparent glaze (watercolour)",
    )
    p.add_argument("--px-per-mm", type=float, help="resolution of captures that declare none")
    p.set_defaults(func=_cmd_mask)

    p = sub.add_parser("vectorize", help="spines, outlines, ribs and uv per exemplar")
    p.add_argument("mask_dir", help="output folder of the mask stage")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument(
        "--annotations", type=Path, help="raw/annotations/<library>: annotations override"
    )
    p.set_defaults(func=_cmd_vectorize)

    p = sub.add_parser("serve", help="the annotation web UI (FastAPI, loopback by default)")
    p.add_argument("--annotations", type=Path, default=Path("raw/annotations"))
    p.add_argument("--masks", type=Path, default=Path("processed/mask"))
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8765)
    p.add_argument("--token", help="required off loopback (or PIPELINE_UI_TOKEN)")
    p.set_defaults(func=_cmd_serve)

    p = sub.add_parser("charts", help="colour-compositing chart cells → chart.json (CIELAB)")
    p.add_argument("inputs", nargs="+", type=Path, help="decoded .exr files or folders")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--n", type=int, help="base paints (grid N+1 × N+1); default: detected")
    p.add_argument(
        "--params",
        action="store_true",
        help="take --n, --paints, --primaries from params.yaml: charts.*",
    )
    p.add_argument("--grid", choices=["auto", "sheet", "detect", "colorchecker"], default="auto")
    p.add_argument(
        "--paints",
        type=Path,
        help="K/S table (CSV) of the paints the chart is mixed from: corrects the colours "
        "for them (the camera's sensitivities must be known)",
    )
    p.add_argument(
        "--primaries",
        help="comma-separated names in --paints that were mixed (default: the five of §5.4)",
    )
    p.set_defaults(func=_cmd_charts)

    p = sub.add_parser("render", help="paint strokes from a released library (the runtime)")
    p.add_argument("--library", type=Path, help="a release folder (holding library.json)")
    p.add_argument("--path", type=Path, help="JSON path file (points, pressure, width, color)")
    p.add_argument("--out", type=Path, help="PNG to write")
    p.add_argument("--demo", type=Path, metavar="OUT", help="paint the demo picture into OUT")
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser("interactions", help="smear pairs: F, B, Ω, Ψ, polylines, operator")
    p.add_argument("inputs", nargs="+", type=Path, help="decoded .exr files or folders")
    p.add_argument("--out", type=Path, required=True)
    p.set_defaults(func=_cmd_interactions)

    p = sub.add_parser("smudges", help="smudge pairs: register before/after, smudging operator")
    p.add_argument(
        "inputs",
        nargs="+",
        type=Path,
        help="BEFORE AFTER raw photos, *-before.dng photos (each with its -after.dng), or a folder",
    )
    p.add_argument("--decoded", type=Path, required=True, help="where the photos were decoded")
    p.add_argument("--out", type=Path, required=True)
    p.set_defaults(func=_cmd_smudges)

    p = sub.add_parser("precompute", help="SDF, pyramids, orientation, neighbourhoods, features")
    p.add_argument("mask_dir")
    p.add_argument("vector_dir")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--sdf", action="store_true", help="also the signed distance field (§4.4.1)")
    p.add_argument("--library", help="take the SDF switch from params.yaml: libraries.NAME.sdf")
    p.set_defaults(func=_cmd_precompute)

    p = sub.add_parser("session", help="add a capture session (raw/NAME, params.yaml)")
    p.add_argument("action", choices=["add"])
    p.add_argument("name", help="session name (letters, digits, _)")
    p.add_argument("sources", nargs="+", help="capture files or folders to copy in")
    p.add_argument("--capture", choices=["sheet", "scan"], default="sheet")
    p.add_argument("--scan-dpi", type=float, help="a scan's dpi, where its files declare none")
    p.set_defaults(func=_cmd_session)

    p = sub.add_parser("library", help="add a library built from a session (params.yaml)")
    p.add_argument("action", choices=["add"])
    p.add_argument("name", help="library name (letters, digits, _)")
    p.add_argument("--session", required=True)
    p.add_argument("--captures", default="", help="file-name prefix of its captures")
    p.add_argument("--kind", choices=["shape", "decorative"], default="shape")
    p.add_argument("--matte", choices=["opaque", "glaze"], default="opaque")
    p.add_argument("--version", default="0.1.0")
    p.add_argument("--sdf", action="store_true", help="signed distance field (§4.4.1)")
    p.set_defaults(func=_cmd_library)

    p = sub.add_parser("release", help="assemble a versioned library from the stage outputs")
    p.add_argument(
        "--name",
        required=True,
        help="library name (a key of params.yaml: libraries, smears, smudges or pigments)",
    )
    p.add_argument("--version", required=True, help="semantic version X.Y.Z")
    p.add_argument("--kind", help="shape | decorative | smear | smudge | pigment")
    p.add_argument("--chart", type=Path, help="pigment: the chart.json to fit the models on")
    p.add_argument(
        "--stage-dir",
        type=Path,
        help="smear / smudge: the interactions or smudges output (default processed/<stage>/NAME)",
    )
    p.add_argument("--out", default="processed/libraries")
    p.add_argument("--tag", action="store_true", help="also run git tag and dvc push")
    p.set_defaults(func=_cmd_release)

    p = sub.add_parser(
        "eval", help="evaluate a stage against simulator truth, or the runtime against exemplars"
    )
    p.add_argument("stage", choices=["decode", "charts", "runtime"])
    p.add_argument("--truth", type=Path, help="decode: simulator truth folder")
    p.add_argument("--decoded", type=Path, help="decode: decoded folder")
    p.add_argument(
        "--paints",
        help="charts: measured K/S of the paints the synthetic charts are made of "
        "(default: the Golden acrylic table shipped in pipeline/pigment/data/)",
    )
    p.add_argument("--n", type=int, default=8, help="charts: base pigments per chart")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3], help="charts: chart seeds")
    p.add_argument(
        "--k",
        type=int,
        choices=range(1, 7),
        metavar="K",
        help="charts: primaries of the KM model, 1-6 (default params.yaml: charts.k)",
    )
    p.add_argument(
        "--library",
        type=Path,
        nargs="+",
        help="runtime: released stroke libraries (default: the latest release of every one "
        "under processed/libraries)",
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_eval)

    p = sub.add_parser("bench", help="benchmark a stage against a baseline in the same run")
    p.add_argument("stage", choices=sorted(BENCH_STAGES))
    p.add_argument("--repeats", type=int, default=5)
    p.set_defaults(func=_cmd_bench)

    p = sub.add_parser("demo-summary", help=argparse.SUPPRESS)
    p.set_defaults(func=_cmd_demo_summary)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run a command; user errors print one line and exit 2."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
