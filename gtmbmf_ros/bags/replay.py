"""Learning from bags: fill a ReplayBuffer with the ``transition`` rows of recorded bags.

Used by ``gtmbmf-train --prefill BAG_DIR`` (core trainer) and the learner node's
``prefill_bags`` parameter. No rclpy: bags are read with rosbags (Jazzy typestore) and
every row is validated with ``load_schema('transition').decode(msg, dims)`` (dims from the
buffer), exactly like a live message; refused rows are counted per cause, never loaded.
Eval transitions (``eval == 1``) are counted and skipped: the learner must not train on
them. Interrupted bags (no metadata.yaml) are skipped with a message.
"""
from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path
from typing import Callable, Iterable


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def prefill_buffer(buffer, bag_dirs: Iterable[str | Path] | str | Path,
                   log: Callable[[str], object] | None = _stderr) -> dict:
    """Load every valid non-eval transition from ``bag_dirs`` (bag folders, run folders or
    record folders) into ``buffer`` (``ReplayBuffer.add``), in bag order then log order.

    Returns ``{"loaded", "eval_skipped", "refused": {cause: n}, "refused_total", "bags",
    "bags_partial", "bags_skipped": [reason, ...], "duplicates"}``. ``duplicates``
    counts rows whose (episode, seq) was already loaded in this call (e.g. the same bag
    given twice); they are not loaded again.
    """
    from ..wire import WireError, load_schema
    from .reader import DeserializeError, as_wire, bag_info, find_bags, iter_messages

    if isinstance(bag_dirs, (str, Path)):
        bag_dirs = [bag_dirs]
    schema = load_schema("transition")
    dims = {"obs_dim": int(buffer.obs.shape[1]), "act_dim": int(buffer.action.shape[1])}
    loaded = eval_skipped = dup = 0
    refused: Counter = Counter()
    bags = partial = 0
    skipped: list[str] = []
    seen: set = set()
    for root in bag_dirs:
        for bag in find_bags(root):
            info = bag_info(bag)
            if not info.readable:
                skipped.append(info.reason)
                if log:
                    log(f"prefill: skipping {info.reason}")
                continue
            bags += 1
            if info.status != "complete":
                partial += 1
            for topic, msgtype, _, msg in iter_messages(bag, {"transition"}):
                if isinstance(msg, DeserializeError):
                    refused["deserialize"] += 1
                    continue
                try:
                    d = schema.decode(as_wire(msg, msgtype), dims)
                except WireError as e:
                    refused[e.cause] += 1
                    continue
                if d["eval"]:
                    eval_skipped += 1
                    continue
                key = (d["episode"], d["seq"])
                if key in seen:
                    dup += 1
                    continue
                seen.add(key)
                buffer.add(d["obs"], d["action"], d["reward"], d["next_obs"],
                           bool(d["terminated"]), bool(d["truncated"]), d["episode"])
                loaded += 1
    out = {"loaded": loaded, "eval_skipped": eval_skipped, "refused": dict(refused),
           "refused_total": sum(refused.values()), "bags": bags, "bags_partial": partial,
           "bags_skipped": skipped, "duplicates": dup}
    if log:
        ref = ", ".join(f"{k}={v}" for k, v in sorted(refused.items())) or "none"
        log(f"prefill: loaded {loaded} transitions from {bags} bag(s) "
            f"({partial} partial, {len(skipped)} skipped); eval skipped {eval_skipped}; "
            f"refused {out['refused_total']} ({ref}); duplicates {dup}")
    return out
