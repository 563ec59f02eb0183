"""wiener stage."""
