"""`python -m gcs_tools` is `bicopter-gcs`."""

import sys

from gcs_tools.apps.cli import gcs_main

sys.exit(gcs_main())
