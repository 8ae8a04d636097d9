# A wavy surface under a bridge that spans it (see samples/bridge/make_bridge.py):
# under the beam the holder must lean across it to clear it.
name: bridge
surface: {file: bridge.surface.yaml, index: 0, normal: auto}
obstacles: [bridge.stl]
cutter: {radius: 5.0, corner_radius: 1.0, length: 25.0, holder: [{radius: 9.0, length: 40.0}]}
tolerances: {profile: 0.1, scallop: 0.1}
sampling: {u: 113, v: 76}
amap: {theta_bins: 72, lambda_step: 1.0, max_tilt: 90.0}
strategy: amap
machine: xyzac-trt
post: {dialect: linuxcnc, tcp: false, feed: 2000, spindle: 12000, tool: 1, clearance: 20.0}
output: out
