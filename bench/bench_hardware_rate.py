"""The hardware rate on this machine: per-sample cost of every process, and the loop at
2048 Hz through the board and the simulator, old form (separate processes) beside new
(the realtime control process, underact_realtime), measured in the same run.

    python bench/bench_hardware_rate.py [--seconds 10] [--frame-set compact] [--fast-baud 460800]
                                        [--link socket|pty]

Runs, each measured over --seconds of steady state (after 2 s of settling):
  board   driver + emulator (Unix socket, 460800 baud, 2048 Hz; and 115200 baud, 1 kHz), prototype
          case x_d1 with config/gains_prototype.yaml, recording joint_states, torque_command
          and supervisor/active_controller at the full rate: old = board_driver, both
          controller nodes, supervisor and the recorder as processes; new = control_loop
          (hardware:=board) recording in-process.  The emulator stands for the board's own
          processor, so it runs SCHED_FIFO 90 (above the loop) in both forms.
  sim     the simulated plant on the wall clock at 2048 Hz and 1 kHz, recording every topic:
          old = plant_simulator (realtime clock), controllers, supervisor, recorder; new =
          control_loop in realtime mode, recording in-process.
  lockstep  1 kHz control and physics, 10 s of x3: the graph and the control process.
With --frame-set compact the board runs use the compact frames (5 bytes each way, PROTOCOL.md)
at 115200 baud for both rates: the thesis's line at the thesis's 1/2048 s.  --fast-baud sets
the baud of the 2048 Hz board runs (default 460800 with full frames, 115200 with compact;
230400, the lowest standard baud that carries 2048 full frames a second, leaves a DRIVE
0.1 ms of the period to spare, README "2048 Hz over 460800 baud").
The emulator listens on a Unix socket (board_emulator --socket; the default); --link pty puts
it on a pty, as a serial device: the wire's byte timing is the same, the operating system's
wake-ups are not (the tty layer hands bytes on in a kernel worker that is not real-time).

Definitions
  per-sample CPU   (utime + stime of the process over the window, from /proc) / samples in it
  board_late_share share of board samples in the window for which the board applied no DRIVE
                   frame computed from that sample (send log: the board sequence number of
                   the sample each command was computed from; emulator trace: what the board
                   applied).  In the old form the driver logs the newest sample it had when
                   the command came, which flatters it.
  board_actuation  the board latching a sample -> the board applying the DRIVE computed from
                   it (both wire times included), p99
  sim_late_share   periods the control process missed or finished after the next deadline
  lockstep_rtf     simulated seconds per wall second

The last line is one JSON object with board_late_share, board_actuation_p99_ms,
board_dropped_frames, sim_late_share, lockstep_rtf_composed, lockstep_rtf_graph.
"""

import benchlib  # first: it puts the run in the built workspace

benchlib.enter_workspace()

import json
import math
import os
import re
import tempfile
import time

import yaml

from underact_board_driver.emulator.cli import DEFAULT_PHYSICS_RATE
from underact_board_driver.emulator.trace import read_trace
from underact_testing.board import EmulatorProcess, match_commands, read_drive_log
from underact_board_driver.compact import COMPACT_FRAME_BYTES
from underact_board_driver.protocol import BOARD_FRAME_BYTES, CMD_DRIVE, HOST_FRAME_BYTES, frame_time
from underact_bringup.graph import RunConfig, realtime_graph, sim_graph
from underact_core.cases import PROTOTYPE_CASES, THESIS_CASES
from underact_bringup.processes import ProcessGroup
from underact_ros.cpu_affinity import move_off


BOARD_TOPICS = ("joint_states", "torque_command", "supervisor/active_controller")


def steal_ticks() -> tuple:
    """(steal, all) jiffies of the machine so far, from /proc/stat."""
    with open("/proc/stat") as f:
        values = [int(v) for v in f.readline().split()[1:]]
    return values[7], sum(values)


def child_pids(pid: int) -> list:
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return []
    out = []
    for tid in tasks:
        try:
            with open(f"/proc/{pid}/task/{tid}/children") as f:
                out += [int(c) for c in f.read().split()]
        except OSError:
            pass
    return out


def command_line(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def percentile(values, q):
    values = sorted(values)
    if not values:
        return math.nan
    return values[min(len(values) - 1, int(round(q * (len(values) - 1))))]


class Counter:
    """A node in the bench process that counts readers per topic (the graph's topology)."""

    def __init__(self):
        import rclpy
        if not rclpy.ok():
            rclpy.init()
        self.node = rclpy.create_node("bench_topology")

    def readers(self, topics) -> dict:
        out = {}
        for t in topics:
            out[t] = len(self.node.get_subscriptions_info_by_topic("/" + t))
        return out

    def writers(self, topics) -> dict:
        return {t: len(self.node.get_publishers_info_by_topic("/" + t)) for t in topics}


LOOP_TOPICS = ("joint_states", "torque_command", "controller1/torque", "controller2/torque",
               "supervisor/active_controller", "supervisor/energy1", "supervisor/energy2",
               "controller1/command", "controller2/command", "clock")


def measure(group, extra_pids, rate, seconds, counter, settle=2.0, started=None):
    """CPU per sample of every process over the window, and messages per sample."""
    if started is not None:
        t_start = started()
    else:
        t_start = time.monotonic()
    time.sleep(settle)
    pids = {label: p.pid for label, p in group.procs.items()}
    pids.update(extra_pids)
    for label, pid in list(pids.items()):       # the control process's recording process, too
        for child in child_pids(pid):
            if "underact_bag.recording_process" in command_line(child):
                pids[f"{label}: its recording process"] = child
    c0 = {label: benchlib.cpu_seconds(pid) for label, pid in pids.items()}
    t0 = time.monotonic()
    time.sleep(seconds)
    t1 = time.monotonic()
    c1 = {label: benchlib.cpu_seconds(pid) for label, pid in pids.items()}
    samples = rate * (t1 - t0)
    cost = {label: (c1[label] - c0[label]) / samples * 1e6 for label in pids}
    readers = counter.readers(LOOP_TOPICS)
    writers = counter.writers(LOOP_TOPICS)
    # a loop topic carries one message per sample while it has a reader, none without one
    # (underact_ros.sample_publisher)
    published = sum(1 for t in LOOP_TOPICS if writers[t] and readers[t])
    taken = sum(readers[t] for t in LOOP_TOPICS if writers[t])
    return {"cost_us": cost, "published": published, "taken": taken, "window": (t0, t1), "t_start": t_start}


def wait_for_drive(trace_path, timeout=30.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            for a in read_trace(trace_path).applied:
                if a.command == CMD_DRIVE and a.duty != 0 and a.flags & 1:
                    return a.t
        except OSError:
            pass
        time.sleep(0.1)
    raise RuntimeError("the board loop never closed: no non-zero duty reached the emulator")


def board_run(form, rate, baud, seconds, tmp, counter, record=True, decimation=1, emulator_priority=90,
              emulator_physics_rate=None, frame_set="full", endpoint="pty"):
    link = os.path.join(tmp, f"board_{form}_{int(rate)}")
    trace_path = os.path.join(tmp, f"emulator_{form}_{int(rate)}.csv")
    send_log = os.path.join(tmp, f"sent_{form}_{int(rate)}.csv")
    bag = os.path.join(tmp, f"board_{form}_{int(rate)}.mcap")
    physics = ("--physics-rate", str(emulator_physics_rate)) if emulator_physics_rate else ()
    emulator = EmulatorProcess(link, trace_path, "--baud", baud, *physics, endpoint=endpoint)
    try:
        os.sched_setscheduler(emulator.proc.pid, os.SCHED_FIFO, os.sched_param(emulator_priority))
    except OSError:
        pass
    run = RunConfig(scenario="board", desired_state=PROTOTYPE_CASES["xd1"], duration=0.0, control_rate=rate,
                    physics_rate=rate, board_port=link, board_baud=baud, controller_arm="arm_prototype.yaml", clock_mode="realtime",
                    controller_gains="gains_prototype.yaml", form=form, record=bag if record else "",
                    record_topics=BOARD_TOPICS, publish_decimation=decimation, board_frame_set=frame_set)
    if form == "realtime" and run.loop_cpu() >= 0:
        # the emulator stands for the board's own processor: off the loop's CPU, as bringup's
        # --emulate keeps it (underact_ros/cpu_affinity.py)
        move_off(run.loop_cpu(), [emulator.proc.pid])
    if form == "realtime":
        specs = realtime_graph(run, tmp)
        params_file = specs[0].params_files[0]
        with open(params_file) as f:
            doc = yaml.safe_load(f)
        doc["board_driver"]["ros__parameters"]["trace_file"] = send_log
        with open(params_file, "w") as f:
            yaml.safe_dump(doc, f, sort_keys=False)
    else:
        specs = sim_graph(run)
        for s in specs:
            if s.executable == "board_driver":
                s.params["trace_file"] = send_log
    group = ProcessGroup(output=None)
    try:
        for spec in specs:
            group.start(spec)
        m = measure(group, {"board_emulator": emulator.proc.pid}, rate, seconds, counter,
                    started=lambda: wait_for_drive(trace_path))
    finally:
        # the nodes first (duty 0, bridge off), then the recorder, then the board
        group.stop(only=[l for l in group.procs if l != "recorder"])
        group.stop()
        emulator.stop()
    t0, t1 = m["window"]
    trace = read_trace(trace_path)
    log = read_drive_log(send_log)
    samples = {s.t for s in trace.samples if t0 <= s.t < t1}
    matched = [(applied, latched) for _, applied, latched in match_commands(log, trace)
               if latched is not None and latched in samples]
    answered = {latched for applied, latched in matched if applied >= latched}
    late_share = 1.0 - len(answered) / len(samples) if samples else math.nan
    actuation = [applied - latched for applied, latched in matched]
    lines = group.lines.get("control_loop" if form == "realtime" else "board_driver", [])
    dropped = None
    for line in reversed(lines):
        found = re.search(r'"dropped_frames": (\d+)', line) or re.search(r"(\d+) dropped", line)
        if found:
            dropped = int(found.group(1))
            break
    board = {}
    loop_report = {}
    for line in lines:
        if "timing: {" in line:
            loop_report = json.loads(line.split("timing: ", 1)[1])
            board = loop_report.get("board", {})
    m["loop_report"] = loop_report
    m["why"] = (f"the loop skipped {board['skipped_samples']} samples that came with a newer one, and sent "
                f"{board['drive_frames_sent']} DRIVE frames for {board['frames']} board frames"
                if board else "")
    m.update(late_share=late_share, actuation_p50_ms=percentile(actuation, 0.5) * 1e3,
             actuation_p99_ms=percentile(actuation, 0.99) * 1e3, dropped=dropped, samples=len(samples),
             stalls=emulator.summary())
    return m


def _cycle_time(r) -> str:
    """The control process's own read-to-write time per cycle, from its timing report."""
    rep = r.get("loop_report") or {}
    if "cycle_time_p50_s" not in rep:
        return ""
    return (f"; its cycle (sample read -> DRIVE written) p50 {rep['cycle_time_p50_s'] * 1e3:.3f} ms "
            f"p99 {rep['cycle_time_p99_s'] * 1e3:.3f} ms")


def sim_run(form, rate, seconds, tmp, counter):
    report = os.path.join(tmp, f"timing_{form}_{int(rate)}.json")
    bag = os.path.join(tmp, f"sim_{form}_{int(rate)}.mcap")
    run = RunConfig(scenario="x3", initial_state=THESIS_CASES["x3"], duration=seconds + 3.0, clock_mode="realtime",
                    control_rate=rate, physics_rate=rate, form=form, record=bag, timing_report=report)
    specs = realtime_graph(run, tmp) if form == "realtime" else sim_graph(run)
    group = ProcessGroup(output=None)
    try:
        for spec in specs:
            group.start(spec)
        required = "control_loop" if form == "realtime" else "plant_simulator"
        m = measure(group, {}, rate, seconds, counter, settle=2.0,
                    started=lambda: _wait_for_start(group, required))
        group.wait_required(seconds + 60)
    finally:
        group.stop(only=[l for l in group.procs if l != "recorder"])
        group.stop()
    with open(report) as f:
        r = json.load(f)
    m["late_share"] = r["late_share"]
    m["report"] = r
    return m


def _wait_for_start(group, label, timeout=30.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if any(("timing" not in l) and ("realtime loop" in l or "realtime plant" in l or "graph matched" in l)
               for l in group.lines.get(label, [])):
            return time.monotonic()
        time.sleep(0.05)
    return time.monotonic()


def lockstep_rtf(form, tmp):
    report = os.path.join(tmp, f"lockstep_{form}.json")
    run = RunConfig(scenario="x3", initial_state=THESIS_CASES["x3"], duration=10.0, control_rate=1000.0,
                    physics_rate=1000.0, form=form, timing_report=report)
    specs = realtime_graph(run, tmp) if form == "realtime" else sim_graph(run)
    group = ProcessGroup(output=None)
    try:
        for spec in specs:
            group.start(spec)
        group.wait_required(600)
    finally:
        group.stop()
    with open(report) as f:
        return json.load(f)["real_time_factor"]


def inprocess_parts(rate, n=4000):
    """CPU per sample of each part inside the control process (same Python, same code)."""
    from underact_core.control_laws import THESIS_GAINS, pd_gains
    from underact_core.hardware import SimulatedHardware
    from underact_core.model import SIMULATION_ARM
    from underact_core.switched_controller import SwitchedController
    from underact_ros import cdr
    hw = SimulatedHardware(SIMULATION_ARM, rate, rate, THESIS_CASES["x3"])
    c = SwitchedController(SIMULATION_ARM, **pd_gains(THESIS_GAINS), control_rate=rate)
    t = {"plant (RK4 period)": 0, "controller1": 0, "controller2": 0, "supervisor": 0, "serialize 7 messages": 0}
    clock = time.thread_time_ns
    for k in range(n):
        s = hw.read()
        a = clock()
        u1 = c.controllers[1].torque(s.x, c.reference, c.dt)
        b = clock()
        u2 = c.controllers[2].torque(s.x, c.reference, c.dt)
        d = clock()
        active = c.supervisor.select(s.stamp * 1e-9, s.x, c.reference)
        e = clock()
        hw.write(u1 if active == 1 else u2)
        f = clock()
        cdr.joint_state(s.stamp, s.x, s.effort)
        for v in (u1, u2, u1, float(active), 0.1, 0.2):
            cdr.float64(v)
        g = clock()
        t["controller1"] += b - a
        t["controller2"] += d - b
        t["supervisor"] += e - d
        t["plant (RK4 period)"] += f - e
        t["serialize 7 messages"] += g - f
    return {k: v / n / 1e3 for k, v in t.items()}


def main():
    parser = benchlib.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="measured window of each run (s)")
    parser.add_argument("--emulator-physics-rate", type=float, default=None,
                        help="the emulated arm's integration rate, Hz (default: board_emulator's, "
                             f"{DEFAULT_PHYSICS_RATE:g}); "
                             "a real arm's physics costs the host nothing, the emulator's shares its 2 cores")
    parser.add_argument("--frame-set", choices=("full", "compact"), default="full",
                        help="board frames: full (2048 Hz over 230400 baud) or compact (2048 Hz over 115200)")
    parser.add_argument("--fast-baud", type=int, default=None, help="baud of the 2048 Hz board runs")
    parser.add_argument("--link", choices=("socket", "pty"), default="socket",
                        help="the emulator's endpoint: a Unix socket (default; board_emulator --socket) or a pty "
                             "(as a serial device); the wire's timing at the baud is modelled either way")
    args = parser.parse_args()
    if args.emulator_physics_rate is not None and not args.emulator_physics_rate > 0:
        parser.error("--emulator-physics-rate must be positive")
    if args.fast_baud is not None and args.fast_baud <= 0:
        parser.error("--fast-baud must be positive")
    if not args.seconds > 0:
        parser.error("--seconds must be positive")
    domain = benchlib.isolate_this_run()
    steal_at_start = steal_ticks()
    print(f"ROS_DOMAIN_ID={domain}; {os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f} at start; "
          f"emulator physics {args.emulator_physics_rate or DEFAULT_PHYSICS_RATE:g} Hz", flush=True)
    counter = Counter()
    results = {}
    compact = args.frame_set == "compact"
    fast_baud = args.fast_baud or (115200 if compact else 460800)
    with tempfile.TemporaryDirectory() as tmp:
        for rate, baud in ((2048.0, fast_baud), (1000.0, 115200)):
            for form in ("realtime", "graph"):
                results[("board", form, rate)] = r = board_run(form, rate, baud, args.seconds, tmp, counter,
                                                               emulator_physics_rate=args.emulator_physics_rate,
                                                               frame_set=args.frame_set, endpoint=args.link)
                print(f"board {form:8s} {rate:6.0f} Hz / {baud} {args.frame_set} over a {args.link}: late share {r['late_share']:.4f}, "
                      f"actuation p50 {r['actuation_p50_ms']:.3f} ms p99 {r['actuation_p99_ms']:.3f} ms, "
                      f"dropped {r['dropped']}, "
                      f"{r['samples']} samples" + (f"; {r['why']}" if r["why"] else "") + _cycle_time(r), flush=True)
        for rate in (2048.0, 1000.0):
            for form in ("realtime", "graph"):
                results[("sim", form, rate)] = r = sim_run(form, rate, args.seconds, tmp, counter)
                print(f"sim   {form:8s} {rate:6.0f} Hz: late share {r['late_share']:.4f}", flush=True)
        rtf = {form: lockstep_rtf(form, tmp) for form in ("realtime", "graph")}
        print(f"lockstep 1 kHz: control process {rtf['realtime']:.1f} x real time, graph {rtf['graph']:.2f} x", flush=True)
    parts = {rate: inprocess_parts(rate) for rate in (1000.0, 2048.0)}

    # ---------------------------------------------------------------- the cost table
    print()
    print("CPU time per control sample (us), per process; messages published / taken per sample")
    rows = []
    for kind in ("board", "sim"):
        for form in ("graph", "realtime"):
            for rate in (1000.0, 2048.0):
                r = results[(kind, form, rate)]
                for label, us in sorted(r["cost_us"].items()):
                    rows.append((kind, form, rate, label, us))
                rows.append((kind, form, rate, "= all processes", sum(r["cost_us"].values())))
                rows.append((kind, form, rate, "messages published / taken", f"{r['published']} / {r['taken']}"))
    print(f"{'path':6s} {'form':9s} {'rate':>6s}  {'process':28s} {'us/sample':>10s}")
    for kind, form, rate, label, value in rows:
        v = f"{value:10.1f}" if isinstance(value, float) else f"{value:>10s}"
        print(f"{kind:6s} {form:9s} {rate:6.0f}  {label:28s} {v}")
    print()
    print("inside the control process, CPU per sample (us) of each part (thread CPU time, this Python):")
    for name in parts[1000.0]:
        print(f"  {name:24s} 1 kHz {parts[1000.0][name]:6.1f}   2048 Hz {parts[2048.0][name]:6.1f}")
    for rate in (1000.0, 2048.0):
        rep = results[("sim", "realtime", rate)]["report"]
        print(f"  control process at {rate:g} Hz (sim, recording every topic): loop thread "
              f"{rep['loop_cpu_us_per_sample']:.1f}, side publisher {rep['publisher_cpu_us_per_sample']:.1f}, "
              f"in-process recorder {rep['recorder_cpu_us_per_sample']:.1f} us/sample; {rep['policy']}")
    board_bytes, host_bytes = (COMPACT_FRAME_BYTES, COMPACT_FRAME_BYTES) if compact else (BOARD_FRAME_BYTES,
                                                                                       HOST_FRAME_BYTES)
    wire = (frame_time(fast_baud, board_bytes) + frame_time(fast_baud, host_bytes)) * 1e3
    new_board = results[("board", "realtime", 2048.0)]
    print(f"\nwire time of the two {args.frame_set} frames at {fast_baud} baud: {wire:.3f} ms "
          f"(target p99 <= {wire + 0.5:.3f} ms); "
          f"old form at 2048 Hz: late share {results[('board', 'graph', 2048.0)]['late_share']:.4f}, "
          f"p99 {results[('board', 'graph', 2048.0)]['actuation_p99_ms']:.3f} ms; "
          f"sim old form 2048 Hz late share {results[('sim', 'graph', 2048.0)]['late_share']:.4f}")
    steal, ticks = (b - a for a, b in zip(steal_at_start, steal_ticks()))
    print(f"load average {os.getloadavg()[0]:.2f} at the end; the hypervisor took {steal / max(ticks, 1):.2%} "
          "of the CPU time during the bench (steal, /proc/stat)")
    benchlib.print_result({"board_late_share": round(new_board["late_share"], 6),
                           "board_actuation_p99_ms": round(new_board["actuation_p99_ms"], 3),
                           "board_dropped_frames": new_board["dropped"],
                           "sim_late_share": round(results[("sim", "realtime", 2048.0)]["late_share"], 6),
                           "lockstep_rtf_composed": round(rtf["realtime"], 2),
                           "lockstep_rtf_graph": round(rtf["graph"], 2)})


if __name__ == "__main__":
    main()
