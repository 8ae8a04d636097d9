"""The point-vector cut simulation: blades along the surface normals, cut by tool poses.

A floor below the stages: the planner's trim and rest steps (`toolpath.trim`,
`toolpath.rest`) and the verification (`verify`) cut the same blades with the same
compiled kernels (`_kernels`), and it imports no stage.
"""
