"""Reading a checkpoint file safely: tensors, dicts, lists and numbers only, every failure naming the file."""

from __future__ import annotations

import pickle
import re
from pathlib import Path

import torch


def read_checkpoint(path: str | Path, map_location="cpu") -> dict:
    """A checkpoint saved by segfly: tensors, dicts, lists and numbers only. Unpickling anything else
    could run code from the file (shared or downloaded run folders), so it is refused, not loaded."""
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as err:  # torch's message advises weights_only=False: not passed on
        refused = re.search(r"GLOBAL (\S+)", str(err))
        if not refused:
            raise ValueError(f"{path}: not a readable PyTorch checkpoint (its pickle is damaged)") from None
        raise ValueError(
            f"{path}: refused: the checkpoint holds pickled objects beyond tensors, dicts and numbers "
            f"(loading them could run code; segfly's checkpoints never do): {refused.group(1)}"
        ) from None
    except (RuntimeError, EOFError, KeyError):
        raise ValueError(
            f"{path}: not a readable PyTorch checkpoint (truncated, corrupt, or not written by torch.save)"
        ) from None
