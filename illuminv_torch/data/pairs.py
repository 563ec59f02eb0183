"""Query/reference place-recognition datasets: two traverses and which reference frame each query shows."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import torch

from .errors import DatasetError
from .sequence import ImageSequence

__all__ = ["PlaceRecognitionPairs", "paired_folders", "pairs_from_csv"]


@dataclass(frozen=True)
class PlaceRecognitionPairs:
    """A query traverse, a reference traverse, and the ground-truth reference index of every query.

    Attributes:
        name: a label for reports, e.g. ``"day_right->night_right"`` (reference -> query).
        query: the query images (e.g. the night traverse).
        reference: the database images (e.g. the day traverse).
        ground_truth: for query ``i``, the index of the reference frame showing the same place.

    Shape:
        - ground_truth: :math:`(N_q,)`, ``int64``.
    """

    name: str
    query: ImageSequence
    reference: ImageSequence
    ground_truth: torch.Tensor

    def __post_init__(self) -> None:
        if self.ground_truth.shape != (len(self.query),):
            raise DatasetError(
                f"{self.name}: ground_truth has shape {tuple(self.ground_truth.shape)}, "
                f"expected ({len(self.query)},)"
            )

    def subset(self, query_indices: list[int]) -> PlaceRecognitionPairs:
        """The same reference traverse with only the queries at ``query_indices``."""
        index = torch.as_tensor(query_indices, dtype=torch.long)
        return PlaceRecognitionPairs(
            self.name, self.query.subset(query_indices), self.reference, self.ground_truth[index]
        )


def paired_folders(
    reference_dir: str | Path, query_dir: str | Path, name: str | None = None
) -> PlaceRecognitionPairs:
    """Two traverse folders whose files with the same name (stem) show the same place.

    Queries are the query folder's images whose stem also exists in the reference folder, in sorted order;
    the reference keeps all its images (extra frames act as distractors).

    Args:
        reference_dir: the database traverse.
        query_dir: the query traverse.
        name: a report label; defaults to ``"<reference>-><query>"``.

    Returns:
        The paired dataset.

    Raises:
        DatasetError: a folder is missing or empty, or no file name is common to both.
    """
    reference = ImageSequence.from_folder(reference_dir)
    query = ImageSequence.from_folder(query_dir)
    index = {stem: i for i, stem in enumerate(reference.stems)}
    keep = [i for i, stem in enumerate(query.stems) if stem in index]
    if not keep:
        raise DatasetError(f"no common file names between {reference_dir} and {query_dir}")
    query = query.subset(keep)
    gt = torch.tensor([index[s] for s in query.stems], dtype=torch.long)
    return PlaceRecognitionPairs(name or f"{reference.name}->{query.name}", query, reference, gt)


def pairs_from_csv(csv_path: str | Path, name: str | None = None) -> PlaceRecognitionPairs:
    """A CSV of ``query,reference`` image paths (header row required), one same-place pair per row.

    Relative paths are resolved against the CSV's folder. The reference traverse is the distinct reference
    paths in order of first appearance; several queries may share one reference.

    Args:
        csv_path: the CSV file with columns ``query`` and ``reference``.
        name: a report label; defaults to the CSV's stem.

    Returns:
        The paired dataset.

    Raises:
        DatasetError: the file is missing, lacks the columns, is empty, or names a missing image.
    """
    csv_path = Path(csv_path)
    if not csv_path.is_file():
        raise DatasetError(f"pairs CSV not found: {csv_path}")
    with csv_path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        if reader.fieldnames is None or not {"query", "reference"} <= set(reader.fieldnames):
            raise DatasetError(f"pairs CSV {csv_path} needs a header with columns 'query' and 'reference'")
        rows = [(row["query"], row["reference"]) for row in reader]
    if not rows:
        raise DatasetError(f"pairs CSV {csv_path} has no rows")
    base = csv_path.parent
    references: dict[Path, int] = {}
    queries: list[Path] = []
    gt: list[int] = []
    for q, r in rows:
        qp, rp = (base / q).resolve(), (base / r).resolve()
        for p in (qp, rp):
            if not p.is_file():
                raise DatasetError(f"pairs CSV {csv_path} names a missing image: {p}")
        gt.append(references.setdefault(rp, len(references)))
        queries.append(qp)
    return PlaceRecognitionPairs(
        name or csv_path.stem,
        ImageSequence("query", tuple(queries)),
        ImageSequence("reference", tuple(references)),
        torch.tensor(gt, dtype=torch.long),
    )
