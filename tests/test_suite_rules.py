"""The suite's own safeguards: every test has a time limit, ports handed to servers are free and
never handed out twice."""

from __future__ import annotations

import socket

import pytest
from conftest import SLOW_TIMEOUT_S
from support import free_port


def test_every_test_runs_under_a_time_limit(request: pytest.FixtureRequest) -> None:
    assert float(request.config.getini("timeout")) == 180  # pyproject's limit, for every test
    for item in request.session.items:  # the slow ones collected with this one
        if item.get_closest_marker("slow"):
            limits = [m.args[0] for m in item.iter_markers("timeout")]
            assert limits and limits[0] >= 60, item.nodeid  # the override, or a test's own


@pytest.mark.slow  # (fast itself: marked to see the slow tests' limit applied to it)
def test_a_slow_test_gets_the_longer_limit(request: pytest.FixtureRequest) -> None:
    assert [m.args[0] for m in request.node.iter_markers("timeout")] == [SLOW_TIMEOUT_S]


def test_free_ports_are_free_distinct_and_below_the_ephemeral_range() -> None:
    with open("/proc/sys/net/ipv4/ip_local_port_range") as f:
        ephemeral = int(f.read().split()[0])
    ports = [free_port(span=2) for _ in range(20)]
    taken = {p + k for p in ports for k in (0, 1)}
    assert len(taken) == 40  # never handed out twice, the next port included
    for port in taken:
        assert port + 1 < ephemeral
        with socket.socket() as s:
            s.bind(("127.0.0.1", port))  # nothing holds it
    with socket.socket() as holder:  # a port something listens on is never handed out
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        assert free_port() != holder.getsockname()[1]
