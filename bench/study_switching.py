"""`python bench/study_switching.py ARGS` runs `ros2 run underact_experiments study switching ARGS`:
the same options and the same output.

    nice -n 10 python bench/study_switching.py [--out DIR] [--variants | --integral | --search | --grid]
"""

import benchlib  # first: it puts the run in the built workspace

benchlib.enter_workspace()

import sys

from underact_experiments.cli import main

if __name__ == "__main__":
    sys.exit(main(["switching", *sys.argv[1:]]))
