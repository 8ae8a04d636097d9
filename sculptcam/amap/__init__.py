"""amap stage."""
