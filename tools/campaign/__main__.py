"""``python -m tools.campaign``: see :mod:`tools.campaign.cli`."""

from tools.campaign.cli import main

if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
