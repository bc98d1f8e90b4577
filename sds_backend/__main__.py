"""`python -m sds_backend run|resume|validate JOB_DIR`, `run-title JOB_DIR...` (a title's glyphs in one
process, the model loaded once), plus `new` and `tiny-prior` helpers, and
`batch new|run|cancel` for many jobs (sds_backend.batch), and `remote --ray ADDRESS run|resume JOB_DIR`
for one job on a Ray cluster (sds_backend.batch.remote)."""
from __future__ import annotations

import argparse
import os
import sys
import unicodedata
from pathlib import Path

from .device import MPS_FALLBACK_ENV

# before torch loads (it reads this once): the ops Apple's MPS lacks run on the CPU (sds_backend.device)
os.environ.setdefault(MPS_FALLBACK_ENV, "1")

from . import batch, protocol  # noqa: E402
from .batch import remote  # noqa: E402


def composed(text: str) -> str:
    """A letter as typed, composed (NFC): an e and a combining acute is é, one letter, as Blender takes it."""
    return unicodedata.normalize("NFC", text)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sds_backend", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    for name, text in (("run", "start the job from step 0"), ("resume", "continue from the job's checkpoint"),
                       ("validate", "check job.json (and result.json if present) without running")):
        sub.add_parser(name, help=text).add_argument("job_dir")
    title = sub.add_parser("run-title", help="a title's glyph jobs one after another, the model loaded once (a "
                                             "glyph with a result keeps it, one with a checkpoint resumes)")
    title.add_argument("job_dirs", nargs="+")
    new = sub.add_parser("new", help="make a job folder from a font's letter")
    new.add_argument("job_dir")
    new.add_argument("--letter", required=True, type=composed)
    new.add_argument("--caption", required=True)
    new.add_argument("--font", default=None)
    new.add_argument("--settings", default="{}", help="JSON object of settings to override")
    tiny = sub.add_parser("tiny-prior", help="write a tiny random text-to-video pipeline (for tests)")
    tiny.add_argument("folder")
    tiny.add_argument("--kind", choices=("modelscope", "wan"), default="modelscope", help="the prior's family")
    batch.add_parser(sub)
    remote.add_parser(sub)
    args = parser.parse_args(argv)

    if args.command == "batch":
        return batch.main(args)
    if args.command == "remote":
        return remote.main(args)

    if args.command in ("run", "resume"):
        from .runner import run_job
        return run_job(args.job_dir, resume=args.command == "resume")
    if args.command == "run-title":
        from .runner import run_title
        return run_title(args.job_dirs)
    try:
        if args.command == "validate":
            job = protocol.read_job(args.job_dir)
            result_note = "no result yet"
            if (Path(args.job_dir) / protocol.RESULT_FILE).exists():
                protocol.read_result(args.job_dir, job)
                result_note = "result valid"
            print(f"job valid: {job['letter']!r}, {len(job['basis']['modes'])} modes, {result_note}")
        elif args.command == "new":
            from .jobs import make_job
            settings = protocol.parse_json(args.settings, "--settings")
            make_job(args.job_dir, args.caption, args.letter, args.font, settings)
            print(f"wrote {args.job_dir}/{protocol.JOB_FILE}")
        else:
            from .priors import FAMILIES
            print(f"wrote {FAMILIES[args.kind].write_tiny_pipeline(args.folder)}")
    except (protocol.ProtocolError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
