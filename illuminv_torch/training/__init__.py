"""Training place-recognition models with the illumination-invariant layer in front (single process or DDP).

See ``docs/training.md``: ``python -m illuminv_torch.training.train --config configs/train.yaml``; the
train loop itself (:func:`illuminv_torch.training.train.run`) is imported from
``illuminv_torch.training.train`` so that ``python -m`` runs that module fresh.
"""

from .data import EvalSplit, PlaceSet, load_data, sample_batch, synthetic_data
from .distributed import DistInfo, init_distributed, shutdown_distributed
from .losses import multi_similarity_loss
from .model import (
    CameraLayer,
    EfficientNetLite,
    EfficientNetLite0,
    Frontend,
    GeM,
    PlaceNet,
    SmallCNN,
    camera_angle,
    crop,
)

__all__ = [
    "CameraLayer",
    "DistInfo",
    "EfficientNetLite",
    "EfficientNetLite0",
    "EvalSplit",
    "Frontend",
    "GeM",
    "PlaceNet",
    "PlaceSet",
    "SmallCNN",
    "camera_angle",
    "crop",
    "init_distributed",
    "load_data",
    "multi_similarity_loss",
    "sample_batch",
    "shutdown_distributed",
    "synthetic_data",
]
