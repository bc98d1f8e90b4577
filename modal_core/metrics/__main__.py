"""`python -m modal_core.metrics CLIP [--letter K --family NAME] [--json]`: one row per metric."""
from __future__ import annotations

import argparse
import json
import math
import sys

from ..errors import ModalCoreError
from .clip import load_clip
from .evaluate import Row, evaluate_clip


def format_value(row: Row) -> str:
    if row.value is None:
        return "—"
    if isinstance(row.value, bool):
        return "yes" if row.value else "no"
    if math.isnan(row.value):
        return "n/a"
    return f"{row.value:.4g}"


def _json_safe(value):
    """NaN (a share of no motion) as null, so the output is strict JSON."""
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m modal_core.metrics", description=__doc__)
    parser.add_argument("clip", help="a clip .npz/.json, or the backend's result.json")
    parser.add_argument("--letter", help="the clip's letter, A-Z (default: the one the clip carries)")
    parser.add_argument("--family", help="the clip's typeface family, held out of the matcher "
                                         "(default: the one the clip carries)")
    parser.add_argument("--json", action="store_true", help="print every metric as JSON")
    args = parser.parse_args(argv)
    try:
        evaluation = evaluate_clip(load_clip(args.clip), args.letter, args.family)
    except (ModalCoreError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(_json_safe(evaluation.to_dict()), indent=1))
        return 0
    arrow = {"lower": "↓", "higher": "↑", "": " "}
    for row in evaluation.rows():
        print(f"{row.name:<22} {arrow[row.better]} {format_value(row):>8}  {row.unit:<14} {row.note}".rstrip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
