# A flat 100 × 80 mm plate.
# Written by samples/make_samples.py: the chair seat's cutter and tolerances, no obstacle.
name: plane
surface: {file: plane.surface.yaml, index: 0, normal: auto}
cutter: {radius: 6.0, corner_radius: 0.5, length: 35.0, holder: [{radius: 10.0, length: 30.0}]}
tolerances: {profile: 0.1, scallop: 0.1}
sampling: {u: 101, v: 101}
amap: {theta_bins: 72, lambda_step: 1.0, max_tilt: 90.0}
strategy: amap
machine: xyzac-trt
output: out/plane
