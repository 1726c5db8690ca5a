# board_driver at the thesis's sample time, 1/2048 s, on the thesis's line, 115200 baud 8N1:
# only the compact frames carry that (5 bytes each way, 88.9 % of the line both ways;
# PROTOCOL.md, "The compact frame set"). The handshake runs on 10-byte frames at 1036 Hz
# (90 % of what they carry at 115200), then CONFIGURE with COMPACT switches the board over.
# Use on top of board_driver.yaml: --params-file board_driver.yaml --params-file this file.
board_driver:
  ros__parameters:
    baud: 115200
    stream_rate: 2048.0
    frame_set: compact
    link_timeout: 0.1           # <= board_watchdog
    sample_margin: 0.05         # duty 0 after 1/2048 s + 50 ms without an accepted frame
    plausibility:
      free_run_rpm: 150.0
      speed_margin: 4.0         # 62.8 rad/s: 21 counts per frame at 2048 Hz (12-bit counters: < 1024)
      elbow_speed: 200.0        # 64 counts per frame at 2048 Hz
      implausible_limit: 5
