import itertools

import can
import pytest

_ids = itertools.count()


@pytest.fixture
def channel(request):
    """A virtual CAN channel name unique to the test."""
    return f"hil-test-{request.node.name}-{next(_ids)}"


@pytest.fixture
def buses(channel):
    """Three Bus objects on one virtual channel: bridge side, ECU side, a spare (injector / listener)."""
    made = [can.Bus(interface="virtual", channel=channel, receive_own_messages=False) for _ in range(3)]
    yield made
    for b in made:
        b.shutdown()
