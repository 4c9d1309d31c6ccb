"""The argument parser of every ``rxr-bench`` command line, a plugin's own included."""

from __future__ import annotations

import argparse
from typing import NoReturn


class UsageParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line and exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")
