"""Dataset readers: images as float RGB tensors in ``[0, 1]``, with paths always given as arguments."""

from .errors import DatasetError
from .gardens_point import GARDENS_POINT_TRAVERSES, gardens_point, gardens_point_root
from .io import IMAGE_SUFFIXES, Resize, list_images, read_image, resized_shape
from .nordland import NORDLAND_SEASONS, nordland
from .pairs import PlaceRecognitionPairs, paired_folders, pairs_from_csv
from .sequence import ImageSequence
from .tilde import TILDE_NIGHT_FRAMES, tilde_cameras, tilde_night_day_split, tilde_root

__all__ = [
    "GARDENS_POINT_TRAVERSES",
    "IMAGE_SUFFIXES",
    "NORDLAND_SEASONS",
    "TILDE_NIGHT_FRAMES",
    "DatasetError",
    "ImageSequence",
    "PlaceRecognitionPairs",
    "Resize",
    "gardens_point",
    "gardens_point_root",
    "list_images",
    "nordland",
    "paired_folders",
    "pairs_from_csv",
    "read_image",
    "resized_shape",
    "tilde_cameras",
    "tilde_night_day_split",
    "tilde_root",
]
