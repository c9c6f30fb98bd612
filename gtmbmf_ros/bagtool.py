"""gtmbmf-bag: look at recorded episode bags (no ROS needed).

  gtmbmf-bag info DIR                         episodes of a run (or of every run under DIR)
  gtmbmf-bag plot DIR --episode N --out ep.png  observations / actions / rewards of one episode
                 [--eval-block B --ordinal K]   (an evaluation episode instead)
  gtmbmf-bag recover DIR                      rebuild interrupted bags (no metadata.yaml)
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _fmt(v, spec=""):
    return "-" if v is None else format(v, spec)


def cmd_info(args) -> int:
    from .bags.reader import list_episodes

    infos = list_episodes(args.dir)
    if not infos:
        print(f"{args.dir}: no bags")
        return 1
    by_run: dict[Path, list] = {}
    for i in infos:
        by_run.setdefault(i.path.parent, []).append(i)
    for run, eps in by_run.items():
        eps.sort(key=lambda i: i.sort_key())
        n_train = sum(1 for i in eps if i.eval is False)
        n_eval = sum(1 for i in eps if i.eval is True)
        print(f"run {run.name}  ({run})  {len(eps)} episode bags: {n_train} train, "
              f"{n_eval} eval")
        print(f"  {'episode':>7}  {'kind':5}  {'steps':>6}  {'return':>12}  {'length':>6}  "
              f"{'status':11}  folder")
        for i in eps:
            idx = "-" if i.index is None else (f"{i.index}.{i.ordinal or 0}" if i.eval
                                               else str(i.index))
            print(f"  {idx:>7}  {i.kind:5}  {_fmt(i.steps):>6}  "
                  f"{_fmt(i.ret, '.4f'):>12}  {_fmt(i.length):>6}  {i.status:11}  {i.path.name}")
        bad = [i for i in eps if i.status != "complete"]
        for i in bad:
            print(f"  note: {i.reason}")
    return 0


def cmd_plot(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from .bags.reader import bag_info, find_bags, read_episode

    want_eval = args.eval_block is not None
    index = args.eval_block if want_eval else args.episode
    if index is None:
        print("give --episode N (training episode) or --eval-block B [--ordinal K]",
              file=sys.stderr)
        return 2
    bags = [b for b in find_bags(args.dir)
            if (i := bag_info(b)).index == index and bool(i.eval) == want_eval
            and (not want_eval or (i.ordinal or 0) == args.ordinal)]
    if not bags:
        what = (f"eval block {index} episode {args.ordinal}" if want_eval
                else f"training episode {index}")
        print(f"{args.dir}: no bag for {what}", file=sys.stderr)
        return 1
    info = bag_info(bags[0])
    if not info.readable:
        print(info.reason, file=sys.stderr)
        return 1
    d = read_episode(bags[0])
    tr = d.transitions
    fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    steps = tr["step"]
    if steps.size:
        for j in range(tr["obs"].shape[1]):
            ax[0].plot(steps, tr["obs"][:, j], label=f"obs[{j}]")
        for j in range(tr["action"].shape[1]):
            ax[1].plot(steps, tr["action"][:, j], label=f"action[{j}]")
        ax[2].plot(steps, tr["reward"], label="reward")
        ax[2].plot(steps, np.cumsum(tr["reward"]), "--", label="return so far")
    for a, lab in zip(ax, ("observation", "action", "reward")):
        a.set_ylabel(lab)
        a.grid(alpha=0.3)
        a.legend(loc="best", fontsize=8)
    ax[2].set_xlabel("step")
    ret = "-" if info.ret is None else f"{info.ret:.3f}"
    fig.suptitle(f"{info.path.parent.name}/{info.path.name}: {info.kind}, {d.steps} steps, "
                 f"return {ret}, {info.status}")
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)
    plt.close(fig)
    print(f"wrote {args.out}")
    return 0


def cmd_recover(args) -> int:
    from .bags.reader import bag_info, find_bags
    from .bags.recovery import recover

    todo = [b for b in find_bags(args.dir) if not bag_info(b).readable]
    if not todo:
        print(f"{args.dir}: no interrupted bags")
        return 0
    rc = 0
    for b in todo:
        try:
            recover(b)
        except ValueError as e:
            print(f"recover: {e}", file=sys.stderr)
            rc = 1
    return rc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="gtmbmf-bag", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("info", help="list a run's episodes")
    p.add_argument("dir")
    p.set_defaults(fn=cmd_info)
    p = sub.add_parser("plot", help="plot one episode to PNG")
    p.add_argument("dir")
    p.add_argument("--episode", type=int, help="training episode index")
    p.add_argument("--eval-block", type=int, help="evaluation block index (instead of --episode)")
    p.add_argument("--ordinal", type=int, default=0, help="episode within the eval block")
    p.add_argument("--out", default="episode.png")
    p.set_defaults(fn=cmd_plot)
    p = sub.add_parser("recover", help="rebuild interrupted bags from their .mcap")
    p.add_argument("dir")
    p.set_defaults(fn=cmd_recover)
    args = ap.parse_args(argv)
    return args.fn(args)


if __name__ == "__main__":
    sys.exit(main())
