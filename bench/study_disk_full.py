"""Disk-full study (issue 11): the recorder on a 2 MiB tmpfs with min_free_mb:=0 records every
graph topic at 1 kHz until the disk is full.  For each run: the exit code, whether stderr has
a traceback, how many [ERROR] lines it printed, the count its last line claims and the count
of messages actually in the file (scanned).  Needs root (mount).

    nice -n 10 python bench/study_disk_full.py --runs 4

Last line: JSON {"runs", "exit_codes", "tracebacks", "error_lines", "claimed", "on_disk"}.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

from mcap.records import Message

from underact_bag.reader import scan_records
from underact_bringup.processes import executable_path
from underact_testing.domain import isolate_this_run


def one_run(work):
    mount_point = os.path.join(work, "tiny")
    os.mkdir(mount_point)
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", mount_point], check=True)
    try:
        bag = os.path.join(mount_point, "full")
        err_path = os.path.join(work, "recorder.err")
        with open(err_path, "w") as err:
            rec = subprocess.Popen([executable_path("underact_bag", "recorder"), "--ros-args", "-p", f"output:={bag}",
                                    "-p", "min_free_mb:=0.0"], stdout=subprocess.DEVNULL, stderr=err)
        pub = subprocess.Popen([sys.executable, "-m", "underact_bag.synthetic", "publish", "--rate", "1000",
                                "--duration", "40"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            code = rec.wait(timeout=90)
        finally:
            pub.kill()
            pub.wait()
            if rec.poll() is None:
                rec.kill()
                rec.wait()
        text = open(err_path).read()
        summary = [line for line in text.splitlines() if line.startswith("recorder: ")]
        claimed = int(summary[-1].split()[1]) if summary else None
        on_disk = sum(isinstance(r, Message) for r in scan_records(bag))
        return {"exit": code, "traceback": "Traceback" in text,
                "errors": sum("[ERROR]" in line for line in text.splitlines()),
                "claimed": claimed, "on_disk": on_disk}
    finally:
        subprocess.run(["umount", "-l", mount_point])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=4)
    args = parser.parse_args()
    isolate_this_run()
    results = []
    for i in range(args.runs):
        with tempfile.TemporaryDirectory() as work:
            results.append(one_run(work))
        print(f"run {i + 1}: {results[-1]}", flush=True)
    print(json.dumps({"runs": len(results), "exit_codes": [r["exit"] for r in results],
                      "tracebacks": sum(r["traceback"] for r in results),
                      "error_lines": [r["errors"] for r in results],
                      "claimed": [r["claimed"] for r in results], "on_disk": [r["on_disk"] for r in results]}))


if __name__ == "__main__":
    main()
