# A calibration drive in the simulator: the true robot's right wheel turns 3 % faster and the left
# 2 % slower than the nominal model says, and its track is 5 % wider (true factor = nominal/(1 + error)).
# An RTK receiver with open sky is the reference. Record: see examples/calibration/README.md.
seed: 10
wheels: {right_error: 0.03, left_error: -0.02, track_error: 0.05}
gnss: {model: rtk, multipath: false}
imu: {rate: 10}
lidar: {enabled: false}
autopilot: {via: [{node: 3346089308}, {node: 3693915194}], loop: false}
