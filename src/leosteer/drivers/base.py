"""The one interface every rotator driver follows, and the limit check they all share.

Angles are the rotator's own joint angles (see `leosteer.rotator`): azimuth may be below 0 or
past 360 where the caps allow it. A driver refuses a command outside the caps' mechanical limits
before anything touches the wire, so a bad plan can never drive a rotator into its end stops.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from types import TracebackType

from ..errors import ProtocolError, RotatorError
from ..rotator import RotatorCaps


class LinkError(ProtocolError):
    """The controller did not answer in time, or the connection to it broke.

    A subclass of ProtocolError (no valid reply arrived) so callers that only care whether the
    exchange worked catch one class; the tracker catches this one to reconnect.
    """


class RotatorDriver(ABC):
    """Commands a rotator in its joint angles; usable as a context manager (closes on exit)."""

    caps: RotatorCaps

    @abstractmethod
    def set_position(self, az_deg: float, el_deg: float) -> None:
        """Start moving toward (az_deg, el_deg); returns without waiting for the move."""

    @abstractmethod
    def get_position(self) -> tuple[float, float]:
        """The position the controller reports now, (az_deg, el_deg)."""

    @abstractmethod
    def stop(self) -> tuple[float, float] | None:
        """Stop both axes; the position the controller reports, when it reports one."""

    def park(self) -> None:
        """Drive to the caps' park position."""
        self.set_position(self.caps.park_az_deg, self.caps.park_el_deg)

    @abstractmethod
    def close(self) -> None:
        """Release the port or socket; safe to call twice."""

    def __enter__(self) -> RotatorDriver:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def check_limits(
    caps: RotatorCaps, az_deg: float, el_deg: float, *, azimuth_only: bool = False
) -> None:
    """Raise RotatorError unless (az_deg, el_deg) lies inside the caps' mechanical limits."""
    if not (math.isfinite(az_deg) and caps.az_min_deg <= az_deg <= caps.az_max_deg):
        raise RotatorError(
            f"azimuth {az_deg!r} deg is outside the {caps.name} limits "
            f"{caps.az_min_deg:g}..{caps.az_max_deg:g} deg; nothing was sent to the rotator. "
            "Command a joint angle inside the limits (re-plan with the same rotator caps)"
        )
    if azimuth_only:
        return
    if not (math.isfinite(el_deg) and caps.el_min_deg <= el_deg <= caps.el_max_deg):
        raise RotatorError(
            f"elevation {el_deg!r} deg is outside the {caps.name} limits "
            f"{caps.el_min_deg:g}..{caps.el_max_deg:g} deg; nothing was sent to the rotator. "
            "Command a joint angle inside the limits (re-plan with the same rotator caps)"
        )
