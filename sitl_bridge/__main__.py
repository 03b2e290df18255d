"""``python -m sitl_bridge``: the same as the ``sitl-bridge`` console script."""

import sys

from sitl_bridge.cli import main

sys.exit(main())
