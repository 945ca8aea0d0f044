"""`python -m curbnet.cli ...`, the same as `curbnet ...`."""
import sys

from . import main

sys.exit(main())
