"""`python -m sitl` runs the vehicle, as `bicopter-sitl` does."""

import sys

from .cli import sitl_main

sys.exit(sitl_main())
