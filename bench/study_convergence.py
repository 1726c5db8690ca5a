"""`python bench/study_convergence.py ARGS` runs `ros2 run underact_experiments study convergence ARGS`:
the same options and the same output.

    nice -n 10 python bench/study_convergence.py
"""

import benchlib  # first: it puts the run in the built workspace

benchlib.enter_workspace()

import sys

from underact_experiments.cli import main

if __name__ == "__main__":
    sys.exit(main(["convergence", *sys.argv[1:]]))
