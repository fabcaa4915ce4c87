"""The project's DBC of the Dataspeed MKZ DBW protocol (``assets/can/dataspeed_mkz.dbc``), loaded once."""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import cantools

DBC_PATH = Path(__file__).resolve().parents[2] / "assets" / "can" / "dataspeed_mkz.dbc"
"""Path of the DBC written from ``shared/reference/dataspeed_dbw_can.md``."""

BRAKE_CMD, BRAKE_REPORT = 0x060, 0x061
THROTTLE_CMD, THROTTLE_REPORT = 0x062, 0x063
STEERING_CMD, STEERING_REPORT = 0x064, 0x065
GEAR_CMD, GEAR_REPORT = 0x066, 0x067
MISC_CMD, MISC_REPORT = 0x068, 0x069
WHEEL_SPEED_REPORT = 0x06A
BRAKE_INFO_REPORT = 0x074

COMMAND_IDS = (BRAKE_CMD, THROTTLE_CMD, STEERING_CMD)
"""The three commands the bridge sends every 20 ms."""

COMMAND_PERIOD_S = 0.02
"""DBW command period, s (50 Hz)."""


@lru_cache(maxsize=1)
def load_dbc() -> cantools.database.can.Database:
    """The parsed DBC (cached; strict parsing: overlapping signals are an error)."""
    return cantools.database.load_file(str(DBC_PATH), strict=True)
