"""The frozen encoder's outputs, computed once per stage (TrainSettings.frozen_features; small runs).

Where a stage feeds an input through the plain encoder (no Rein), that encoding cannot change over the epochs:
the encoder is frozen and there is no augmentation. Stage (i) and the thermal regimes without Rein train their
head on the image's features, the fusion variant reads RGB_aligned's, and stage (ii) aligns to RGB_aligned's
per-block tokens. Computed once, every epoch after costs the trainable part alone. Every frame and its
encodings stay in memory, which suits the CPU run's small inputs, not ViT-B at full size.
"""

from __future__ import annotations

import logging

import torch
from torch.utils.data import Dataset

from segfly.base.progress import Progress

log = logging.getLogger(__name__)

# cached key -> (the input it encodes, which output of the encoder: its final features or its per-block tokens)
ENCODINGS = {
    "features": ("image", "final"),
    "aligned_features": ("aligned", "final"),
    "aligned_layers": ("aligned", "layers"),
}


def frozen_encodings(stage: str, thermal_rein: bool, validation: bool) -> tuple[str, ...]:
    """The ENCODINGS a stage's training (or ``validation``) batches can carry precomputed."""
    if stage == "rgb" or (stage == "thermal" and not thermal_rein):
        return ("features",)
    if stage == "fusion":
        return ("aligned_features",)
    if stage == "adapt" and not validation:  # its validation reads thermal through Rein
        return ("aligned_layers",)
    return ()


class FrozenFeatures(Dataset):
    """The samples of ``dataset``, each with the ``encodings`` (ENCODINGS keys) of ``encoder``, computed once in
    batches of ``batch_size`` on ``device`` and kept (on the CPU) with the samples."""

    def __init__(self, dataset, encoder, encodings: tuple[str, ...], device, batch_size: int, what: str = "frames"):
        self._samples = [dict(dataset[i]) for i in range(len(dataset))]
        progress = Progress(f"encoding {what} once (frozen encoder)", len(self._samples), log)
        was_training = encoder.training
        encoder.eval()
        with torch.no_grad():
            for start in range(0, len(self._samples), batch_size):
                chunk = self._samples[start : start + batch_size]
                for key in encodings:
                    source, output = ENCODINGS[key]
                    final, layers = encoder(torch.stack([s[source] for s in chunk]).to(device))
                    for i, sample in enumerate(chunk):
                        sample[key] = final[i].cpu() if output == "final" else [t[i].cpu() for t in layers]
                progress.step(len(chunk))
        encoder.train(was_training)

    def __len__(self) -> int:
        return len(self._samples)

    def __getitem__(self, index: int) -> dict:
        return self._samples[index]
