# board_driver on the prototype: 1 kHz board frames at 115200 baud 8N1 (86.8 % of the
# board->host line, 78.1 % of host->board; see src/underact_board_driver/PROTOCOL.md).
board_driver:
  ros__parameters:
    port: /dev/ttyUSB0          # or the path board_emulator prints (its --link symlink)
    baud: 115200
    stream_rate: 1000.0         # board frames per second; refused if the baud cannot carry it
    write_timeout: 0.05         # s; a write that blocks longer is dropped (board watchdog covers it)
    reconnect_interval: 0.5     # s between attempts to reopen a lost port
    link_timeout: 0.1           # s without an accepted frame while running = a gap: motor off, re-handshake;
                                #   must not exceed board_watchdog
    handshake_timeout: 0.2      # s before CONFIGURE / ZERO is sent again
    board_watchdog: 0.1         # s without a DRIVE frame -> the board forces duty 0 (sent in CONFIGURE)
    command_timeout: 0.05       # s without torque_command -> the driver sends duty 0
    sample_margin: 0.05         # s: no accepted frame for one period + this -> every DRIVE carries duty 0
    torque_limit: 2.68          # N m: commands are clamped to +-this: the most a duty can ask of the motor
                                #   (2 n kt V / Ra: full reverse voltage against the free-run back-EMF)
    max_command: 13.4           # N m (5 x torque_limit): a command beyond +-this is refused and counted
    plausibility:               # a frame whose counter step implies more than these speeds is dropped
      free_run_rpm: 150.0       # motor free-run speed at the gearbox output (thesis 5.3)
      speed_margin: 4.0         # shoulder limit = free_run_rpm x this = 62.8 rad/s (Table 5.2's constants give 44.8)
      elbow_speed: 200.0        # rad/s, the passive elbow's own limit
      implausible_limit: 5      # implausible frames in a row -> reference lost: motor off, ZERO again
    rate_window: 1.0            # s over which the board's stream rate is measured from its sequence numbers
    rate_tolerance: 1.5         # observed / configured rate above this: motor off; below 1/this: flagged
    log_throttle: 1.0           # s: repeated events of one kind are summed into one log line per this
    velocity_cutoff_hz: 50.0    # first-order low-pass on the difference quotient; 0 = raw difference
    encoder:
      ppr: [1072.0, 1024.0]     # shoulder at the gearbox output (16 ppr x 67), elbow optical
      quadrature: 4             # counts per line (the board's quadrature-encoder module counts every edge)
      direction: [1.0, 1.0]     # +1 or -1: sign of counts vs joint angle
    motor:                      # Table 5.2 (DCMotor defaults); supply_voltage is the duty's full scale
      Ra: 2.4
      La: 0.01
      kt: 0.004
      ke: 0.004
      Jm: 5.6e-08
      Bm: 1.6e-06
      gear_ratio: 67.0
      supply_voltage: 12.0
    diagnostics_period: 1.0     # s between diagnostics messages
    log_period: 10.0            # s between link summaries in the log
    trace_file: ""              # CSV of DRIVE frames sent (seq, command time, send time), for bench/
