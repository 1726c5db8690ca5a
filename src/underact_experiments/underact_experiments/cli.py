"""`study roa|robustness|gains ...`: one command per study (ros2 run underact_experiments study ...).

Each prints a progress bar on stderr, writes its results folder (JSON and PNG) and prints
one JSON line with the folder and its headline figures.  Bad arguments give one line on
stderr and exit status 2.
"""
from __future__ import annotations

import argparse
import json
import sys

from .runner import StudyError
from .studies import gains, robustness, roa

STUDIES = {"roa": roa, "robustness": robustness, "gains": gains}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="study", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="study", required=True)
    for name, module in STUDIES.items():
        sp = sub.add_parser(name, help=module.__doc__.splitlines()[0], description=module.__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(sp)
    return p


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    try:
        summary = STUDIES[args.study].run(args)
    except StudyError as e:
        print(f"study {args.study}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"study {args.study}: interrupted", file=sys.stderr)
        return 130
    print(json.dumps(summary, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
