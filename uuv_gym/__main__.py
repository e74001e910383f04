"""``python -m uuv_gym``: the same command line as the ``uuv-gym`` script."""

from __future__ import annotations

import sys

from uuv_gym.commands.cli import main

if __name__ == "__main__":
    sys.exit(main())
