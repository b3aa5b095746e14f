"""Firefly, the paper's RGB and thermal segmentation baseline (section 4, supplement "Firefly Details").

A frozen DINOv3 ViT encoder, point-wise MLP heads, and Rein adapters for the thermal branch, trained
in three stages on a dataset in SegFly's published layout (ours or the official download). Needs the
optional extra: ``pip install -r envs/firefly.txt`` (PyTorch).
"""

try:
    import torch  # noqa: F401
except ImportError as err:  # pragma: no cover - exercised only without the extra
    raise ImportError(
        "segfly.firefly needs PyTorch: pip install -r envs/firefly.txt "
        "(the CPU build; on a GPU machine install a CUDA build of the same version)"
    ) from err
