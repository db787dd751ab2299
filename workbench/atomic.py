"""Atomic file writes for the workbench: the one recipe of :mod:`ga.atomic`, re-exported here."""

from ga.atomic import atomic_write_bytes, atomic_write_text

__all__ = ["atomic_write_bytes", "atomic_write_text"]
