"""Codec speed: encode/decode microseconds for the hot-path messages (no assertions).

    .venv/bin/python bench/wire_codec.py
"""
import timeit

import numpy as np

from gtmbmf_ros.wire import load_schema


def main() -> None:
    for name, dims, vals in [
        ("observation", {"obs_dim": 3, "act_dim": 1},
         dict(seq=1, episode=0, step=0, obs=np.ones(3), eval=0)),
        ("observation", {"obs_dim": 10_000, "act_dim": 1},
         dict(seq=1, episode=0, step=0, obs=np.ones(10_000), eval=0)),
        ("transition", {"obs_dim": 3, "act_dim": 1},
         dict(seq=1, episode=0, step=0, obs=np.ones(3), action=np.ones(1), reward=-1.0,
              next_obs=np.ones(3), terminated=0, truncated=0, eval=0)),
    ]:
        s = load_schema(name)
        m = s.encode(vals, dims)
        enc = min(timeit.repeat(lambda: s.encode(vals, dims), number=200, repeat=5)) / 200
        dec = min(timeit.repeat(lambda: s.decode(m, dims), number=200, repeat=5)) / 200
        print(f"{name:12s} obs_dim={dims['obs_dim']:6d}: encode {enc * 1e6:7.1f} us, "
              f"decode {dec * 1e6:7.1f} us")


if __name__ == "__main__":
    main()
