"""``python -m companion.check_params``: validate parameter files without flying.

Prints one line per file that loads and exits 0; for the first file that does not, prints its
one-line error on stderr and exits 2.
"""

from __future__ import annotations

import argparse
import sys

from companion.errors import ConfigError
from companion.params import load_vehicle


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m companion.check_params", description=__doc__)
    parser.add_argument("--vehicle", help="vehicle parameter file (YAML)")
    parser.add_argument("--gains", help="gain file (YAML)")
    parser.add_argument("--profile", help="landing profile (YAML)")
    args = parser.parse_args(argv)
    try:
        if args.vehicle or not (args.gains or args.profile):
            v = load_vehicle(args.vehicle)
            print(f"vehicle ok: mass {v.mass_kg} kg, hover rotor speed {v.hover_rotor_speed_rad_s:.1f} rad/s")
        if args.gains:
            from companion.gainfile import load_gain_file

            g = load_gain_file(args.gains)
            print(f"gains ok: K = ({g.k[0]:.4g}, {g.k[1]:.4g})")
        if args.profile:
            from companion.profile import load_profile

            p = load_profile(args.profile)
            print(f"profile ok: {p}")
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
