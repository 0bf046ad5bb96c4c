"""pets_torch."""
