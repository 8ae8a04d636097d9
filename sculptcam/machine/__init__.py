"""The machine: machine files (`spec`), the xyzac-trt kinematics (`kinematics`) and the
part setup on its table with the points links must clear (`setup`).

A floor below the stages: the A-map's machine-limit test, the post-processor and the
verification all use it, and it imports no stage.
"""
