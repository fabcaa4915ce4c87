"""Typed errors of the perception package."""
from __future__ import annotations


class PerceptionError(Exception):
    """Base class of perception errors."""


class WeightsError(PerceptionError, ValueError):
    """A weights file is missing, unreadable, corrupt, or not a person detector / 3D box model.

    The message names the file and what is wrong with it.
    """
