"""``python -m pipeline sample``: the sample session (``params.yaml: sample``)."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

HELP = "generate the sample session (params.yaml: sample)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("raw/sample"))


def main(args: argparse.Namespace) -> int:
    from pipeline.parallel import ordered_map
    from pipeline.params import load_params
    from pipeline.simulate.sample import sample_requests, simulate_request

    out = Path(args.out)
    if out.exists():
        shutil.rmtree(out)
    requests = sample_requests(
        load_params("sample"), out, load_params("decode")["px_per_mm"], load_params("charts")["n"]
    )
    for _ in ordered_map(simulate_request, requests, desc="sample", unit="capture"):
        pass
    print(f"sample session in {out}")
    return 0
