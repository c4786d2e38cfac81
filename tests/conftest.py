"""Fixtures shared by several test modules."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def model():
    """The trainer's URDF in a continuous MultibodyPlant: (plant, context, joint permutation)."""
    from pydrake.multibody.plant import MultibodyPlant

    from iras_drake.systems.trainer_plant import joint_permutation, load_trainer_model

    plant = MultibodyPlant(0.0)
    load_trainer_model(plant)
    plant.Finalize()
    return plant, plant.CreateDefaultContext(), joint_permutation(plant)


# --- suite-wide: no test leaves a socket listening beyond loopback -------------------------------

_REPORTED: set[tuple] = set()


def listening_beyond_loopback(pids: list[int] | None = None) -> set[tuple]:
    """(pid, ip, port) of the sockets of this process (and its live children) that listen on a
    non-loopback address (``0.0.0.0``, ``::`` or a real interface)."""
    import ipaddress

    import psutil

    me = psutil.Process()
    procs = [me] + me.children(recursive=True) if pids is None else [psutil.Process(p) for p in pids]
    out = set()
    for proc in procs:
        try:
            conns = proc.net_connections(kind="inet")
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        for c in conns:
            if c.status != psutil.CONN_LISTEN or not c.laddr:
                continue
            ip = c.laddr.ip.split("%")[0]
            try:
                loop = ipaddress.ip_address(ip).is_loopback
            except ValueError:
                loop = False
            if not loop:
                out.add((proc.pid, ip, c.laddr.port))
    return out


@pytest.fixture(autouse=True)
def _no_socket_listens_beyond_loopback(request):
    """Fail any test after which a socket of the test process listens beyond loopback."""
    yield
    new = listening_beyond_loopback() - _REPORTED
    if new:
        _REPORTED.update(new)
        pytest.fail(f"{request.node.nodeid} left sockets listening beyond loopback: {sorted(new)}",
                    pytrace=False)


# --- the wall-clock tests: marked, so the README's test command runs them alone -----------------


def pytest_collection_modifyitems(config, items) -> None:
    """Every test of the ``device_wallclock`` xdist group (paced to the wall clock, with bounds in
    ms) is also marked ``wallclock``: the README's test command runs them after the parallel
    tests, serially and beside nothing else, as a loaded second core stalls a 1 kHz link."""
    for item in items:
        group = item.get_closest_marker("xdist_group")
        if group is not None and (group.args[:1] == ("device_wallclock",)
                                  or group.kwargs.get("name") == "device_wallclock"):
            item.add_marker(pytest.mark.wallclock)
