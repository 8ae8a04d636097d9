"""Exact geometry: NURBS surfaces, differential geometry, cutter, scene. Imports no stage."""
