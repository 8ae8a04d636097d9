"""toolpath stage."""
