"""`study NAME ...`: one command per study (ros2 run underact_experiments study ...).

The batch studies (roa, robustness, gains) print a progress bar on stderr, write their results
folder (JSON and PNG) and print one JSON line with the folder and their headline figures.  The
in-process and board studies (switching, convergence, outer-loop, prototype-gains,
switching-board, compact-frame, controllers) print a table and, as their last line, one JSON
object.  Bad arguments give one line on stderr and exit status 2.
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys

from .arguments import OneLineParser
from .runner import StudyError
from .studies import (compact_frame, controllers, convergence, gains, outer_loop, prototype_gains, robustness,
                      roa, switching, switching_board)

STUDIES = {"roa": roa, "robustness": robustness, "gains": gains, "switching": switching,
           "convergence": convergence, "switching-board": switching_board, "compact-frame": compact_frame,
           "outer-loop": outer_loop, "prototype-gains": prototype_gains, "controllers": controllers}
COMMAND = ("ros2", "run", "underact_experiments", "study")


def parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="study", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="study", required=True)
    for name, module in STUDIES.items():
        sp = sub.add_parser(name, help=module.__doc__.splitlines()[0], description=module.__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(sp)
    return p


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = parser().parse_args(argv)
    except SystemExit as e:          # --help (0) or an argument error (2, its line already printed)
        return e.code if isinstance(e.code, int) else 2
    args.command = shlex.join([*COMMAND, *argv])
    module = STUDIES[args.study]
    try:
        summary = module.run(args)
    except StudyError as e:
        print(f"study {args.study}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"study {args.study}: interrupted", file=sys.stderr)
        return 130
    if summary is not None:          # None: a study mode that prints a table only
        print(json.dumps(summary, sort_keys=getattr(module, "SORT_SUMMARY_KEYS", True)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
