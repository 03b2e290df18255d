# companion --config /etc/shipdeck/companion.yaml (docs/deploy.md): every option of the
# command line, validated on load (companion/config_file.py); options given on the command line
# override these. Relative paths are taken from this file's directory.
mode: service                      # wait for the ground station's landing request (docs/mavlink.md)
autopilot: /dev/ttyAMA0,921600     # the flight controller's TELEM2 (PX4 MAV_1_CONFIG, ArduPilot SERIAL2)
# ship: udpin:0.0.0.0:14560        # the ship's deck ODOMETRY on its own link (default: the autopilot's)
autopilot_type: auto               # auto (HEARTBEAT.autopilot), px4 or ardupilot
gains: gains.yaml                  # the gain file synthesised for this vehicle and sea
vehicle: vehicle.yaml
profile: profile.yaml
# signing_key: signing.key         # MAVLink 2 signing (docs/safety.md), mode 600
link_timeout_s: 10
time_source: wall                  # a real autopilot
log: /var/log/shipdeck         # one sortie-NNNN-<time>/ per sortie, service.json, companion.log
log_keep_sorties: 100              # sortie directories kept (the oldest deleted first)
log_max_total_mb: 4000             # the whole log directory at most this big
log_max_file_mb: 20                # companion.log rotated at this size (3 old files kept)
ready_period_s: 30                 # the "ready" STATUSTEXT repeated this often while waiting
verbose: 1
