# The robot standing still for the IMU and GPS noise (sgd fit-covariance): a u-blox 6 with 2.5 m CEP
# and quickly changing errors (correlation time 0.1 s; the default 120 s needs hours of recording).
seed: 5
start: {node: 3346089308}
autopilot: null
gnss: {model: ublox6, cep: 2.5, multipath: false, bias_tau: 0.1}
lidar: {enabled: false}
