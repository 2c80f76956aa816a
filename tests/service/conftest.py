"""Fixtures shared by the service's swarm tests."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from companion.adapters.mqtt.broker import BrokerUnavailableError, MosquittoBroker
from companion.demo_swarm import broker_users


@pytest.fixture
def demo_broker() -> Iterator[MosquittoBroker]:
    """A private Mosquitto with the three-UAV demo's users and ACL."""
    try:
        b = MosquittoBroker(broker_users(3))
    except BrokerUnavailableError as exc:  # pragma: no cover - make test installs it
        pytest.skip(str(exc))
    with b:
        yield b
