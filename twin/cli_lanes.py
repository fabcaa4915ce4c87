"""``twin`` lane-perception commands: eval-lanes."""
from __future__ import annotations

import click


def register(main: click.Group, bench_group: click.Group) -> None:
    """Add these commands to the ``twin`` group and its ``bench`` subgroup."""
