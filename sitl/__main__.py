"""``python -m sitl``: the SITL command line."""

import sys

from sitl.cli import main

sys.exit(main())
