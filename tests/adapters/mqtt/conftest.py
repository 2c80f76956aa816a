from __future__ import annotations

from collections.abc import Iterator

import pytest

from companion.adapters.mqtt.broker import MosquittoBroker

USERS = {"uav1": "pw-uav1", "uav2": "pw-uav2", "uav3": "pw-uav3"}


@pytest.fixture
def broker() -> Iterator[MosquittoBroker]:
    """A real Mosquitto on a free loopback port, with password file and ACL."""
    with MosquittoBroker(USERS) as b:
        yield b
