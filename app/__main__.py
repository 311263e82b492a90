"""`python -m app`: the desktop application (same options as `armcal gui`)."""

import sys

from armcal.cli import main

sys.exit(main(["gui", *sys.argv[1:]]))
