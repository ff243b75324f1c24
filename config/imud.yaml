# imud default configuration: one built-in fake device, so the daemon runs on any machine.
#   imud run -c config/imud.yaml        then, in another terminal:   imud monitor
# Installed as /etc/imud/imud.yaml by docs/install-pi.md (systemd/imud.service reads it).
# Every key, its unit and range: docs/config.md. Examples for real sensors:
# config/phidgets.yaml, config/xsens.yaml, config/both.yaml.

preset: default            # core choices: default (9D, quaternion, earth frame, ZUPT, noise-adaptive
                           # rest thresholds on the raw acc, velocity guard, gyro bias and tilt from
                           # each rest; imud/config.py CORE_PRESETS) or thesis

core: {}                   # core keys override the preset, e.g.  core: {beta: 0.05, n: 100}

devices:
  - name: imu0             # topics imud/imu0/<kind>
    kind: fake
    rate_hz: 250.0         # Hz; the thesis's Phidgets rate (100 for an Xsens-like device)
    trajectory: demo       # the thesis's test motions in turn; or kuka_linear, kuka_semicircle,
                           # volksbot_straight_slow/_fast, volksbot_curve, volksbot_circle, ...
    realtime: true         # paced by the clock like a real sensor
    loop: true
    seed: 0                # sensor errors (noise, bias, drift, scale) of a 1044_0-class IMU
    orientation_offset: false   # true: add the thesis's orientation-dependent offsets (sec. 4.1.2)

daemon:
  pub_endpoint: tcp://0.0.0.0:5555     # state for laptops on the network (imud monitor tcp://PI:5555)
  ctl_endpoint: tcp://127.0.0.1:5556   # control: loopback only unless CURVE keys are configured
  record_path: ""          # record every raw sample from start (under systemd: below /var/lib/imud)
  log_level: info
  cpu: -1                  # all threads on the last CPU: each hand-off wakes a thread on the
                           # running core (null: let the scheduler spread them)
