"""The scalar path's cost, this tree against another revision, in one process (A/B).

    nice -n 10 python bench/bench_scalar_path.py [--against main]

Making the model, the control laws and the switching rule array-generic (for the batch
simulator) must not slow down one arm: the realtime control process, the board emulator
and simulate() call them with floats.  This extracts underact_core from REV (git archive)
into a temporary folder, imports both versions side by side and times the same calls,
interleaved, the least CPU time of 40 blocks each (a shared machine's noise only ever adds
time, and process time leaves out the time the process waits for a core).
Last line: JSON {call: new / old time ratio}.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def load(path):
    sys.path.insert(0, path)
    import underact_core.closed_loop  # noqa: F401  (imports the rest)
    import underact_core.switched_controller  # noqa: F401
    mods = {k: sys.modules.pop(k) for k in list(sys.modules) if k.startswith("underact_core")}
    sys.path.remove(path)
    return mods


def calls(m):
    M, S = m["underact_core.model"], m["underact_core.switched_controller"]
    Sw = m["underact_core.switching"]
    p = M.SIMULATION_ARM
    ctl = S.SwitchedController(p, switching=Sw.IMPROVED_SWITCHING)
    ctl.step(0, (1.0, 0.0, 1.0, 0.0))
    sup = Sw.Supervisor()
    sup.select(0.0, (1.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 0.0))
    k = [0]

    def step():
        k[0] += 1
        ctl.step(k[0], (0.3, 0.5, 0.2, 0.7))
    return {
        "integrate, moving (10 steps)": (lambda: M.integrate(p, (0.3, 0.5, 0.2, 0.7), 0.1, 1e-3, 10), 200),
        "integrate, elbow stuck (10 steps)": (lambda: M.integrate(p, (0.0, 0.0, 0.2, 0.0), 0.001, 1e-3, 10), 200),
        "stick_slip_step with an event": (lambda: M.stick_slip_step(p, (0.3, 0.5, 0.2, 0.001), (0.1, 0.0), 1e-3), 500),
        "SwitchedController.step (improved)": (step, 3000),
        "Supervisor.select (eq. 3.37)": (lambda: sup.select(0.1, (0.3, 0.5, 0.2, 0.7), (0.0, 0.0, 0.0, 0.0)), 5000),
    }


def block(f, n):
    """CPU time per call over n calls (process time: a descheduled process does not count)."""
    t = time.process_time()
    for _ in range(n):
        f()
    return (time.process_time() - t) / n


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", default="main", help="git revision to compare with (default main)")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        try:
            archive = subprocess.run(["git", "-C", HERE, "archive", a.against, "src/underact_core/underact_core"],
                                     capture_output=True, check=True).stdout
        except subprocess.CalledProcessError as e:
            print(f"bench_scalar_path: cannot read {a.against}: {e.stderr.decode().strip()}", file=sys.stderr)
            return 2
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        old = calls(load(os.path.join(tmp, "src", "underact_core")))
        new = calls(load(os.path.join(HERE, "src", "underact_core")))
    ratios = {}
    print(f"{'call':38s} {a.against + ' us':>10} {'this us':>10} {'ratio':>7}")
    for name, (f_old, n) in old.items():
        f_new = new[name][0]
        t_old = t_new = float("inf")
        for _ in range(40):          # interleaved: both see the same moments of the machine
            t_old = min(t_old, block(f_old, n))
            t_new = min(t_new, block(f_new, n))
        ratios[name] = round(t_new / t_old, 3)
        print(f"{name:38s} {t_old * 1e6:10.2f} {t_new * 1e6:10.2f} {t_new / t_old:7.3f}", flush=True)
    print(json.dumps(ratios))
    return 0


if __name__ == "__main__":
    sys.exit(main())
