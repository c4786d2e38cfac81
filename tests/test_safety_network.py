"""Servers listen on loopback unless asked; the suite-wide check really sees a wildcard socket."""

from __future__ import annotations

import socket

from conftest import listening_beyond_loopback


def test_the_check_sees_a_wildcard_listener_and_not_a_loopback_one():
    wild = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    loop = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        wild.bind(("0.0.0.0", 0))
        wild.listen()
        loop.bind(("127.0.0.1", 0))
        loop.listen()
        found = {port for _, _, port in listening_beyond_loopback()}
        assert wild.getsockname()[1] in found
        assert loop.getsockname()[1] not in found
    finally:
        wild.close()
        loop.close()


def test_project_meshcat_binds_loopback_and_warns_for_another_host(capsys):
    from iras_drake.diagram.visualizer import local_meshcat

    mc = local_meshcat(port=0)
    assert mc.web_url().startswith("http://127.0.0.1:")
    assert not listening_beyond_loopback()
    del mc
    from iras_drake.web.security import bind_host

    assert bind_host("0.0.0.0", what="Meshcat") == "0.0.0.0"
    assert "reachable from other machines" in capsys.readouterr().err


def test_visualizer_scenario_meshcat_is_loopback():
    from iras_drake.diagram import build_diagram
    from iras_drake.scenario import Scenario

    sc = Scenario()
    sc.visualizer.enabled = True
    sc.trajectory.duration_s = 0.2
    built = build_diagram(sc)
    assert built.meshcat is not None and "127.0.0.1" in built.meshcat.web_url()
    assert not listening_beyond_loopback()
