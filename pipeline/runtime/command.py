"""``python -m pipeline render``: paint strokes from a released library (docs/runtime.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "paint strokes from a released library (the runtime)"

DEMO_BRUSHES = ("dry_brush", "watercolour")
"""The stroke libraries of the demo picture (the real scan's joins them when released)."""
DEMO_DECORATIVE = ("vine", "scroll", "chain")
"""The decorative libraries whose patterns run along the demo's bottom row (DecoBrush)."""
DEMO_PEN = "pen_ada"
"""The pen library whose artist's pressure paints the demo's mouse-drawn stroke."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--library", type=Path, help="a release folder (holding library.json)")
    parser.add_argument("--path", type=Path, help="JSON path file (points, pressure, width, color)")
    parser.add_argument("--out", type=Path, help="PNG to write")
    parser.add_argument(
        "--svg", type=Path, help="with --library and --path: also write the strokes as SVG"
    )
    parser.add_argument("--demo", type=Path, metavar="OUT", help="paint the demo picture into OUT")
    parser.add_argument(
        "--painting", type=Path, help="replay a studio painting (processed/paintings/NAME.json)"
    )
    parser.add_argument(
        "--libraries",
        type=Path,
        default=Path("processed/libraries"),
        help="where a painting's libraries are released (default processed/libraries)",
    )


def _demo_canvas():
    """The demo picture, painted with the latest release of each library it uses."""
    from pipeline.library import latest_release, load
    from pipeline.runtime.render import demo_picture

    names = list(DEMO_BRUSHES)
    if Path("processed/libraries/real_dry_brush").is_dir():
        names.append("real_dry_brush")
    brushes = {name: load(latest_release(name)) for name in names}
    pigment = load(latest_release("acrylic_thin"))
    smear, smudge = (load(latest_release(name)) for name in ("smear", "smudge"))
    pen = load(latest_release(DEMO_PEN)) if Path("processed/libraries", DEMO_PEN).is_dir() else None
    decorative = tuple(
        load(latest_release(name))
        for name in DEMO_DECORATIVE
        if Path("processed/libraries", name).is_dir()
    )
    return demo_picture(brushes, pigment, smear, smudge, pen, decorative)


def _painting_canvas(path: Path, libraries: Path):
    """A studio painting replayed with its own releases of its libraries."""
    import json

    from pipeline.runtime.painting import PaintingError, open_libraries, parse_painting, replay

    try:
        obj = json.loads(path.read_bytes())
    except (OSError, ValueError, RecursionError) as exc:
        raise PaintingError(f"{path}: not a readable painting ({exc})") from None
    painting = parse_painting(obj, str(path))
    return replay(painting, open_libraries(painting, libraries))


def main(args: argparse.Namespace) -> int:
    from pipeline.atomic import write_bytes_atomic
    from pipeline.library import LibraryError, load
    from pipeline.runtime.render import read_path_file, render_paths, strokes_svg

    if not args.demo and not (args.painting and args.out):
        if not (args.library and args.path and args.out):
            print(
                "error: render needs --library, --path and --out (or --painting FILE --out "
                "OUT, or --demo OUT)",
                file=sys.stderr,
            )
            return 2
    try:
        if args.demo:
            canvas, out = _demo_canvas(), args.demo
        elif args.painting:
            canvas, out = _painting_canvas(args.painting, args.libraries), args.out
        else:
            spec = read_path_file(args.path)
            canvas, strokes = render_paths(load(args.library), spec)
            out = args.out
            opacity = [s["opacity"] for s in spec["strokes"]]
            svg = strokes_svg(strokes, canvas, opacity) if args.svg else None
    except (ValueError, LibraryError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    canvas.save(out)
    print(f"rendered {out}")
    if args.svg and not (args.demo or args.painting):
        write_bytes_atomic(args.svg, svg.encode())
        print(f"wrote {args.svg}")
    return 0
