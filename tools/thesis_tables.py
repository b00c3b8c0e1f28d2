"""``python -m tools.thesis_tables``: the old name of ``python -m tools.thesis`` (package tools/thesis/)."""

import sys

from tools.thesis.__main__ import main

if __name__ == "__main__":
    sys.exit(main())
