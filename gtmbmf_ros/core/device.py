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


def bf16_matmul_native(device: torch.device) -> bool:
    """Whether bfloat16 matmuls run on dedicated units here (CUDA, or a CPU with AMX or
    AVX512-BF16); elsewhere torch emulates them, slower than float32 (plan_precision=bf16)."""
    if device.type != "cpu":
        return True
    checks = ("_is_amx_tile_supported", "_is_avx512_bf16_supported")
    try:
        return any(getattr(torch.cpu, c)() for c in checks if hasattr(torch.cpu, c))
    except RuntimeError:
        return False
