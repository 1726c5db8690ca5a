"""The command-line parser of the package's commands (study, identify, excitation)."""
import argparse


class OneLineParser(argparse.ArgumentParser):
    """An argument error is one line on stderr ('PROG: error: ...'), exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")
