"""Gain synthesis for the invariant-ellipsoid heave controller (paper Section III).

The package directory also holds the gain files the companion flies with:
``paper_ss6.yaml`` (the paper's Section IV.B design) and ``files/ss3.yaml`` ... ``ss7.yaml``
(one per sea state). The companion finds them without importing this package (it uses
``importlib.util.find_spec("gains")``), so this ``__init__`` must stay free of cvxpy: the design
modules (:mod:`gains.design`, :mod:`gains.noise`, :mod:`gains.optimize`) import cvxpy and are
imported explicitly.
"""

from pathlib import Path

__version__ = "0.1.0"

PACKAGE_DIR = Path(__file__).resolve().parent
PAPER_GAIN_FILE = PACKAGE_DIR / "paper_ss6.yaml"
SEA_STATE_FILES_DIR = PACKAGE_DIR / "files"
