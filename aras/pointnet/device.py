"""Which torch device to train and label on: cpu unless cuda is asked for and present."""

from __future__ import annotations

import logging
import re

import torch

log = logging.getLogger(__name__)

CHOICES = ("cpu", "cuda", "auto")


def resolve_device(requested: str | torch.device = "cpu") -> torch.device:
    """`cpu`; `cuda` or `cuda:N` (falls back to cpu with a warning when no GPU works, or the
    machine has no GPU N); `auto` (cuda if any). Anything else, `cuda:x` among them (it
    passed, and would have failed in int() on a machine with a GPU), is a ValueError."""
    requested = str(requested)
    if requested not in CHOICES and not re.fullmatch(r"cuda:\d+", requested):
        raise ValueError(f"unknown device '{requested}' (one of {', '.join(CHOICES)}, or cuda:N "
                         "with N a GPU's index, 0, 1, ...)")
    if requested == "cpu":
        return torch.device("cpu")
    if cuda_usable():
        index = int(requested.split(":", 1)[1]) if requested.startswith("cuda:") else 0
        if index < torch.cuda.device_count():
            return torch.device("cuda" if requested == "auto" else requested)
        log.warning("device '%s' asked for but this machine has %d GPU(s); using the CPU",
                    requested, torch.cuda.device_count())
        return torch.device("cpu")
    if requested != "auto":
        log.warning("device '%s' asked for but CUDA is not available; using the CPU", requested)
    return torch.device("cpu")


def cuda_usable() -> bool:
    """True only when a CUDA device exists and a tiny kernel actually runs on it."""
    if not torch.cuda.is_available():
        return False
    try:
        torch.ones(1, device="cuda").add_(1).item()
    except (RuntimeError, AssertionError):  # driver / build mismatch: fall back cleanly
        return False
    return True
