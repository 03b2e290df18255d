"""Companion-computer runtime: invariant-ellipsoid ship-deck landing over MAVLink.

Importing the package sets MAVLink 2 up (see :mod:`companion.mav`) lazily: only modules that
talk MAVLink import pymavlink, so the maths can be used without it.
"""

import os

os.environ["MAVLINK20"] = "1"

__version__ = "0.1.0"
