"""Real rotators: one driver interface, SPID and rotctld drivers, and a SPID emulator."""

from .base import LinkError, RotatorDriver, check_limits

__all__ = ["LinkError", "RotatorDriver", "check_limits"]
