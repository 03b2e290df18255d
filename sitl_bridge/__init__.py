"""The simulated world (sea, deck, wind, sensor noise) and the simulated autopilot bridge.

Kept tiny on purpose: importing :mod:`sitl_bridge` imports nothing heavy. Use the submodules,
e.g. ``from sitl_bridge.sea import paper_sea`` or ``from sitl_bridge.deck import DeckHeave``.
"""
