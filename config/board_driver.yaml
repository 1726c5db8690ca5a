# board_driver on the prototype: 1 kHz board frames at 115200 baud 8N1 (86.8 % of the
# board->host line, 78.1 % of host->board; see src/underact_board_driver/PROTOCOL.md).
board_driver:
  ros__parameters:
    port: /dev/ttyUSB0          # or the path board_emulator prints (its --link symlink)
    baud: 115200
    stream_rate: 1000.0         # board frames per second; refused if the baud cannot carry it
    write_timeout: 0.05         # s; a write that blocks longer is dropped (board watchdog covers it)
    reconnect_interval: 0.5     # s between attempts to reopen a lost port
    link_timeout: 0.25          # s without a good frame while running = a gap: motor off, re-handshake
    handshake_timeout: 0.2      # s before CONFIGURE / ZERO is sent again
    board_watchdog: 0.1         # s without a DRIVE frame -> the board forces duty 0 (sent in CONFIGURE)
    command_timeout: 0.05       # s without torque_command -> the driver sends duty 0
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
