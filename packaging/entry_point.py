"""The frozen application's start: the `armcal` console script (armcal.cli:main)."""

import sys

from armcal.cli import main

sys.exit(main())
