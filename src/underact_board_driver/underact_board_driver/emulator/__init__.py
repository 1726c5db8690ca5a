"""board_emulator: the dsPIC board and the prototype arm behind a serial port.

It plays the board's side of the protocol (firmware.BoardFirmware, or with --firmware c the C core of firmware/core) on a pseudo-terminal
it creates (it prints the device path to give the driver), on a Unix socket it listens on
(--socket PATH: the driver's port is then PATH) or on a given serial port, and
runs the prototype arm (PROTOTYPE_ARM driven by PROTOTYPE_MOTOR: the armature voltage, held,
gives the link torque n kt (V - ke n dq1) / Ra, integrated with back-EMF inside each step by
underact_core.model.integrate_drive) in real time at its own physics rate.

What it models
  - the wire: a pty carries bytes instantly, a UART does not.  Bytes from the host are
    delivered one byte time (10 bits / baud) apart, and a board frame leaves the port
    when its last byte would have: the latencies match the real link at --baud;
  - the board: duty -> armature voltage (duty / 2047 x 12 V) on H-bridge 1 while it is
    enabled (duty 0 brakes: the armature is shorted), coasting (no torque) while disabled;
    16-bit counters that wrap, counting encoder edges (floor of angle / count size), with
    ZERO as an offset; the watchdog of the CONFIGURE frame; streaming at its rate;
  - faults (--drop-rate, --flip-rate, --latency-ms, --disconnect-after/--reconnect-after,
    --fault-after), and the wiring faults the driver's S6 rules catch (--freeze-encoder,
    --reverse-motor, --ignore-duty/--ignore-duty-after: board.WiringFaults).

Clock: by default the arm runs in real time.  --clock lockstep runs it on a virtual clock
instead: one stream period per frame the host answers with (run_lockstep), so a closed
loop through the emulator gives the same result however loaded the machine is.

Disconnect on a pty: the emulator closes the pty (the driver's reads fail as on an
unplugged USB adapter) and removes the --link symlink; after --reconnect-after seconds it
opens a new pty and points the symlink at it.  The board itself stays powered: the arm
keeps moving, the counters keep counting and its watchdog trips because no DRIVE frame
arrives.  Give the driver the symlink path.  On a socket the emulator hangs up on the
driver and removes the socket file, and listens there again after --reconnect-after.

The package, by responsibility:
  plant.py      ArmPlant: the arm and its motor, integrated between events
  link.py       LinkFaults (byte damage) and UartLine (byte timing of the wire at a baud)
  endpoints.py  PtyEndpoint, SocketEndpoint, SerialEndpoint: where the bytes go
  trace.py      Trace: the CSV event trace tests and benchmarks read
  events.py     Event (what can happen) and EventQueue (which happens next)
  board.py      BoardEmulator: the event loops, real time and lockstep; WiringFaults
  cli.py        the board_emulator command line (python -m underact_board_driver.emulator)
"""
