# The paper's Fig. 8 benchmark: a chair seat under an arch (see samples/make_samples.py).
name: chair-seat
surface: {file: chair_seat.surface.yaml, index: 0, normal: auto, domain: {u: [0, 1], v: [0, 1]}}
obstacles: [arch.stl]
cutter: {radius: 6.0, corner_radius: 0.5, length: 35.0, holder: [{radius: 10.0, length: 30.0}]}
tolerances: {profile: 0.1, scallop: 0.1}
sampling: {u: 201, v: 201}
amap: {theta_bins: 72, lambda_step: 1.0, max_tilt: 90.0}
strategy: amap
paths: {postures: smooth}
machine: xyzac-trt
post: {dialect: linuxcnc, tcp: false, feed: 2000, spindle: 12000, tool: 1, clearance: 20.0}
output: out
