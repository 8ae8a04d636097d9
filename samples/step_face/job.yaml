# The rational B-spline floor of part.step (face 8, untrimmed) between its two walls.
# The walls (walls.stl, tessellated from the same solid by make_part.py) are the
# obstacles; the domain keeps the contact 8 mm from each wall.
name: step-floor
surface: {file: part.step, face: 8, normal: auto, domain: {u: [0, 1], v: [0.2, 0.8]}}
obstacles: [walls.stl]
cutter: {radius: 3.0, corner_radius: 1.0, length: 30.0, holder: [{radius: 8.0, length: 30.0}]}
tolerances: {profile: 0.05, scallop: 0.05}
sampling: {u: 81, v: 49}
amap: {theta_bins: 36, lambda_step: 2.0, max_tilt: 60.0}
strategy: amap
machine: xyzac-trt
output: out/step_floor
