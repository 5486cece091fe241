"""Errors that carry a message fit for the user: the bad value, the valid range and the fix."""


class LeosteerError(Exception):
    """Bad input or an unusable resource. The command line prints the message alone and exits 2."""


class ElementsError(LeosteerError):
    """A TLE/OMM file or a satellite selection that cannot be used."""


class StationError(LeosteerError):
    """A station, minimum elevation or horizon mask that cannot be used."""


class TimeWindowError(LeosteerError):
    """A time or time window that cannot be used."""


class RotatorError(LeosteerError):
    """A rotator description (preset, TOML, overrides) that cannot be used."""


class ProtocolError(LeosteerError):
    """Bytes or lines from a rotator controller that do not follow its protocol."""
