"""`python -m gcs_tools` is `bicopter-gcs`."""

import sys

from .cli import gcs_main

sys.exit(gcs_main())
