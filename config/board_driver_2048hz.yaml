# board_driver at the thesis sample time, 1/2048 s: 2048 board frames per second need at
# least 204800 baud.  230400 carries them (88.9 % board->host, 80.0 % host->board), but a
# DRIVE may not follow the last one closer than its frame time, 0.39 ms of the 0.49 ms
# period, so a command that is 0.1 ms late waits for the line.  460800 (44.4 % / 40.0 %,
# frame time 0.195 ms; the firmware's BRG 3, make BAUD=460800) leaves the loop 0.29 ms:
# through the emulator it answered all but 0 to 1 of 20480 samples, against 53 at 230400
# (bench/bench_hardware_rate.py, README "2048 Hz over 460800 baud").
# Use on top of board_driver.yaml: --params-file board_driver.yaml --params-file this file.
board_driver:
  ros__parameters:
    baud: 460800
    stream_rate: 2048.0
    # the safety limits are in rad/s, N m and seconds, not per frame: the same at 2048 Hz
    link_timeout: 0.1           # <= board_watchdog
    sample_margin: 0.05         # duty 0 after 1/2048 s + 50 ms without an accepted frame
    plausibility:
      free_run_rpm: 150.0
      speed_margin: 4.0         # 62.8 rad/s: 21 counts per frame at 2048 Hz
      elbow_speed: 200.0        # 64 counts per frame at 2048 Hz
      implausible_limit: 5
