"""`python -m sitl` runs the vehicle, as `bicopter-sitl` does."""

import sys

from sitl.cli import sitl_main

sys.exit(sitl_main())
