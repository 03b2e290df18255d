"""Physical constants shared by every package. The only gravity constant in the project."""

GRAVITY_M_S2: float = 9.80665
"""Standard gravity (m/s^2), ISO 80000-3. NED: gravity points along +z (down)."""

KNOT_M_S: float = 0.514444
"""One knot in m/s."""
