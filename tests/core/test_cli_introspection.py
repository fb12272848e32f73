"""``agrigraph topics | echo | hz`` against a running graph."""

from __future__ import annotations

import json
import signal
from pathlib import Path

from tests.core.support import agrigraph, endpoint, wait_for_line, write_graph


def test_topics_echo_and_hz_see_a_running_graph(tmp_path: Path) -> None:
    ep = endpoint()
    graph = write_graph(tmp_path, f"""
graph: introspect
zenoh: {{endpoint: {ep}}}
nodes:
  - id: gps
    module: agrigraph.examples.gps_walk
    params: {{rate_hz: 20}}
    outputs: {{fix: /i/fix}}
  - id: smoother
    module: agrigraph.examples.smoother
    inputs: {{fix: /i/fix}}
    outputs: {{smoothed: /i/smoothed}}
""")
    launch = agrigraph("launch", str(graph))
    try:
        wait_for_line(launch, "graph introspect up")
        topics = agrigraph("topics", "--json", "--endpoint", ep)
        out, _ = topics.communicate(timeout=60)
        table = json.loads(out.strip().splitlines()[-1])
        assert table["/i/fix"] == {"type": "sensor_msgs/msg/NavSatFix", "publishers": ["gps.fix"],
                                   "subscribers": ["smoother.fix"]}
        assert table["/i/smoothed"]["publishers"] == ["smoother.smoothed"]

        echo = agrigraph("echo", "/i/smoothed", "-n", "2", "--timeout", "30", "--endpoint", ep)
        out, _ = echo.communicate(timeout=60)
        assert echo.returncode == 0, out
        assert out.count("# /i/smoothed [geometry_msgs/msg/PointStamped]") == 2
        assert "frame_id: wgs84" in out

        hz = agrigraph("hz", "/i/fix", "--duration", "3", "--endpoint", ep)
        out, _ = hz.communicate(timeout=60)
        rates = [float(line.split()[1]) for line in out.splitlines() if line.startswith("/i/fix:") and "Hz" in line]
        assert rates and 15.0 < rates[-1] < 25.0, out
    finally:
        launch.send_signal(signal.SIGINT)
        launch.communicate(timeout=30)
    assert launch.returncode == 0
