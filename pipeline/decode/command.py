"""``python -m pipeline decode``: captures to rectified linear EXR (docs/stages/decode.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.errors import InputError

HELP = "decode captures to rectified linear EXR"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("inputs", nargs="+", help="capture files or folders")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--no-sheet",
        action="store_true",
        help="no rectification (a ColorChecker photo, a flatbed scan)",
    )
    parser.add_argument(
        "--capture",
        choices=["sheet", "scan"],
        default="sheet",
        help="how the session was captured (params.yaml: sessions): scan = --no-sheet",
    )
    parser.add_argument(
        "--scan-dpi",
        type=float,
        help="a scan's resolution when its file declares none (a scale bar on the sheet "
        "overrides both)",
    )
    parser.add_argument(
        "--session",
        help="take --capture and --scan-dpi from params.yaml: sessions.NAME",
    )


def capture_files(items: list[str]) -> list[Path]:
    """The captures named on the command line, folders expanded to their files.

    A session folder may carry the simulator's truth and its own notes (a README, a
    licence), and a stopped writer's dot-files: none of them is a capture.
    """
    from pipeline.atomic import is_hidden
    from pipeline.decode.raw_input import NOTE_SUFFIXES

    inputs: list[Path] = []
    for item in items:
        path = Path(item)
        if not path.is_dir():
            inputs.append(path)
            continue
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
    return inputs


def main(args: argparse.Namespace) -> int:
    from pipeline.decode.stage import run_decode
    from pipeline.params import load_params

    inputs = capture_files(args.inputs)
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
