"""Opening a python-can bus from the CLI options, with the checks done before anything is sent.

``--can-interface`` must be one of python-can's interfaces (``can.interfaces.VALID_INTERFACES``:
socketcan, pcan, kvaser, vector, virtual, …), ``--can-channel`` a non-empty name, ``--bitrate`` one of the
standard CAN bit rates. A channel that cannot be opened raises :class:`~controllers.dbw.errors.BusOpenError`.
"""
from __future__ import annotations

from dataclasses import dataclass

import can

from controllers.dbw.errors import BusOpenError, HilConfigError

VALID_INTERFACES = tuple(sorted(can.interfaces.VALID_INTERFACES))
"""Interface names python-can knows."""

STANDARD_BITRATES = (10_000, 20_000, 50_000, 83_333, 100_000, 125_000, 250_000, 500_000, 800_000, 1_000_000)
"""Accepted ``--bitrate`` values, bit/s (the Dataspeed bus runs at 500 kbit/s)."""

DEFAULT_BITRATE = 500_000
"""The Dataspeed DBW bus bit rate, bit/s."""


@dataclass(frozen=True)
class BusConfig:
    """Where the DBW bus is.

    Parameters
    ----------
    interface : str
        python-can interface name (one of :data:`VALID_INTERFACES`).
    channel : str
        Channel (``can0``, ``PCAN_USBBUS1``, ``0``, or any name for ``virtual``).
    bitrate : int
        Bit rate, bit/s (one of :data:`STANDARD_BITRATES`; ignored by ``virtual``).
    """

    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: int = DEFAULT_BITRATE

    def __post_init__(self) -> None:
        validate_bus_config(self.interface, self.channel, self.bitrate)


def validate_bus_config(interface: str, channel: str, bitrate: int) -> None:
    """Refuse an unknown interface, an empty channel or a non-standard bit rate (naming the field)."""
    if interface not in VALID_INTERFACES:
        raise HilConfigError(f"--can-interface {interface!r} is not a python-can interface; allowed: "
                             f"{', '.join(VALID_INTERFACES)}")
    if not isinstance(channel, str) or not channel.strip():
        raise HilConfigError("--can-channel must be a non-empty channel name (e.g. can0, PCAN_USBBUS1, 0)")
    if bitrate not in STANDARD_BITRATES:
        raise HilConfigError(f"--bitrate {bitrate!r} is not a standard CAN bit rate; allowed: "
                             f"{', '.join(str(b) for b in STANDARD_BITRATES)} bit/s")


def open_bus(config: BusConfig) -> can.BusABC:
    """Open the bus (nothing is sent); :class:`BusOpenError` names the interface and channel on failure."""
    kwargs = {"interface": config.interface, "channel": config.channel}
    if config.interface != "virtual":
        kwargs["bitrate"] = config.bitrate
    else:
        kwargs["receive_own_messages"] = False
    try:
        return can.Bus(**kwargs)
    except (can.CanError, OSError, ImportError, ValueError, TypeError, NotImplementedError, AttributeError) as err:
        raise BusOpenError(f"could not open CAN channel {config.channel!r} on interface {config.interface!r}: "
                           f"{type(err).__name__}: {err}") from None
