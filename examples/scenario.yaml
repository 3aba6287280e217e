# A simulator scenario (sgd log record --sim --scenario examples/scenario.yaml; later sgd drive --sim).
# Every key is optional; see README "The simulator" and sgd/sim/scenario.py for all keys and defaults.
seed: 7
duration: 300
wheels: {right_error: 0.03, left_error: -0.02, track_error: 0.05}   # for sgd calibrate-odom to find
gnss: {model: ublox6, multipath: true}
obstacles:
  - {type: car, at: {forward: 18, left: 1.5}, heading: 10, from: 0}
  - {type: pedestrian, path: [{forward: 12, left: -4}, {forward: 12, left: 4}], speed: 1.2, from: 8, loop: true}
  - {type: bollard, at: {forward: 25, left: 0}, diameter: 0.05}
user:
  events: [{at: 30, action: release, hand: left}, {at: 33, action: grab, hand: both}, {at: 60, action: speed, value: 0.6}]
# The default autopilot: the 505 m loop through Lohmühlenpark past Berliner Tor 21.
autopilot: {via: [{node: 3346089308}, {node: 3693915194}, {node: 5018571331}, {node: 752086203}, {node: 5126613807}], speed: 1.0, loop: true}
