"""Sphinx configuration of the API reference: ``python -m sphinx -W -b html docs/api docs/api/_build``."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the checkout's package, not an installed copy

project = "illuminv_torch"
author = "illuminv_torch developers"
extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.mathjax"]
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True  # "Attributes:" as fields: NamedTuple fields are not documented twice
napoleon_custom_sections = ["Shape"]  # kornia-style "Shape:" sections
autodoc_typehints = "description"  # signatures stay short; the types are listed with the arguments
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": True}
exclude_patterns = ["_build"]
html_theme = "alabaster"
nitpicky = False
