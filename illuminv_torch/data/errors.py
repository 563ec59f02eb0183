"""The one exception type every dataset reader raises for bad input on disk."""

from __future__ import annotations

__all__ = ["DatasetError"]


class DatasetError(ValueError):
    """A dataset folder, file or layout that cannot be used, with a message naming the problem.

    Raised for missing folders, unreadable or non-image files, mixed image sizes, empty folders and traverses
    whose file names do not line up. It subclasses :class:`ValueError` so callers that only know the standard
    exceptions still catch it.
    """
