"""One place that seeds every random source a run uses."""
from __future__ import annotations

import random

import numpy as np
import torch


def seed_everything(seed: int, threads: int = 1) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    torch.set_num_threads(threads)
