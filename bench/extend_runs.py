"""Continue finished bench runs to a larger budget, from their final checkpoint.

    .venv/bin/python bench/extend_runs.py --budget 3000 --out runs/ext "runs/ksweep/pendulum/K64_(shipped)_s1" ...

Each source run folder (a ``paper_bench.py`` run: ``done.json`` holds its overrides) is copied
to ``OUT/<name>``, and training resumes there (``resume: true``) up to ``--budget`` env steps
with the same overrides; the source is left untouched. Prints steps to the threshold.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import run_training, steps_to  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--budget", type=int, required=True)
    ap.add_argument("--out", type=Path, default=Path("runs/ext"))
    ap.add_argument("--config", default="config/pendulum.yaml")
    ap.add_argument("--threshold", type=float, default=-200.0)
    args = ap.parse_args()
    for src in args.runs:
        over = {**json.loads((src / "done.json").read_text()), "total_steps": args.budget}
        dst = args.out / src.name
        if not dst.exists():                 # else: a finished or interrupted extension
            shutil.copytree(src, dst)
            (dst / "done.json").unlink()
        ev = run_training(args.config, over, dst)
        print(f"{src.name} to {args.budget}: steps to {args.threshold:g}: "
              f"{steps_to(ev, args.threshold)}, last eval {float(ev[-1]['eval_return']):.0f} "
              f"at {ev[-1]['env_steps']}", flush=True)


if __name__ == "__main__":
    main()
