"""The ``device`` setting turned into a torch device, refused in one line when it is absent."""
from __future__ import annotations

import torch

from .config import device_problem


def resolve_device(name: str) -> torch.device:
    """``auto``: the first CUDA device if torch sees one, else the CPU; ``cpu``; ``cuda``;
    ``cuda:N``.  Raises ValueError (one line) for a malformed name or a CUDA device this
    machine does not have."""
    problem = device_problem(name)
    if problem:
        raise ValueError(problem)
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    device = torch.device(name)
    if device.type == "cuda":
        if not torch.cuda.is_available():
            build = "a CPU-only torch build" if torch.version.cuda is None else \
                f"torch built for CUDA {torch.version.cuda}, but no usable GPU or driver"
            raise ValueError(f"device {name!r}: CUDA is not available on this machine "
                             f"({build}); use device=cpu or device=auto")
        count = torch.cuda.device_count()
        if device.index is not None and device.index >= count:
            raise ValueError(f"device {name!r}: this machine has {count} CUDA device"
                             f"{'s' if count != 1 else ''} (cuda:0 .. cuda:{count - 1})")
    return device
