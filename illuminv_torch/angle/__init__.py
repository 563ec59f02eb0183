"""angle stage."""
