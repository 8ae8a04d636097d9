# Cutters for `sculptcam select-cutter JOB --tools samples/tools.yaml`: each entry has
# the fields of a job's `cutter:` (mm) and a name. select-cutter computes every
# cutter's A-map on the job's samples, obstacles and machine and picks the largest
# that reaches every sample point (on the chair seat each A-map takes minutes).
tools:
  - {name: bull R8 r1, radius: 8.0, corner_radius: 1.0, length: 40.0,
     holder: [{radius: 12.0, length: 30.0}]}
  - {name: bull R6 r0.5, radius: 6.0, corner_radius: 0.5, length: 35.0,
     holder: [{radius: 10.0, length: 30.0}]}
  - {name: ball R5, radius: 5.0, corner_radius: 5.0, length: 35.0,
     holder: [{radius: 8.0, length: 30.0}]}
  - {name: ball R3, radius: 3.0, corner_radius: 3.0, length: 25.0,
     holder: [{radius: 6.0, length: 30.0}]}
