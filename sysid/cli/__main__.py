"""``python -m sysid.cli``."""
import sys

from . import main

sys.exit(main())
