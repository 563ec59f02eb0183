"""linalg stage."""
