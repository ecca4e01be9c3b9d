"""Composer walkers."""

from tmt_dmc.walkers.quadruped import Quadruped

__all__ = ["Quadruped"]
