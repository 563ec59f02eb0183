"""chromaticity stage."""
