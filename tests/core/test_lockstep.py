"""Lockstep replay: the same recording through a stateful node twice gives identical bytes."""

from __future__ import annotations

import signal
from pathlib import Path

import numpy as np

from agrigraph import msgs
from agrigraph.record import McapWriter, read_messages
from tests.core.support import agrigraph, endpoint, wait_for_line, write_graph


def _input_recording(path: Path, n: int = 300) -> None:
    rng = np.random.default_rng(7)
    with McapWriter(path) as w:
        for i in range(n):
            t = 1_700_000_000_000_000_000 + i * 50_000_000
            lat = float("nan") if i % 97 == 5 else 50.0 + rng.normal(0, 1e-5)
            w.write("/in/fix", msgs.new("sensor_msgs/msg/NavSatFix", header=msgs.header(t, "gps"), latitude=lat,
                                        longitude=7.0 + rng.normal(0, 1e-5)), t)


def _replay_once(tmp: Path, source: Path, name: str) -> list[tuple[str, int, bytes]]:
    ep = endpoint()
    graph = write_graph(tmp, f"""
graph: lockstep
zenoh: {{endpoint: {ep}}}
external: {{/in/fix: sensor_msgs/msg/NavSatFix}}
nodes:
  - id: smoother
    module: agrigraph.examples.smoother
    params: {{alpha: 0.1}}
    use_sim_time: true
    inputs: {{fix: /in/fix}}
    outputs: {{smoothed: /out/smoothed}}
  - id: smoother2
    module: agrigraph.examples.smoother
    params: {{alpha: 0.5}}
    use_sim_time: true
    inputs: {{fix: /in/fix}}
    outputs: {{smoothed: /out/smoothed2}}
record: {{topics: [/out/smoothed, /out/smoothed2]}}
""", name=f"{name}.yaml")
    out = tmp / f"{name}.mcap"
    launch = agrigraph("launch", str(graph), "--record", str(out))
    wait_for_line(launch, "graph lockstep up")
    try:
        replay = agrigraph("replay", str(source), "--lockstep", "--endpoint", ep,
                           "--wait-nodes", "smoother,smoother2,agrigraph-recorder")
        text, _ = replay.communicate(timeout=240)
        assert replay.returncode == 0, text
    finally:
        launch.send_signal(signal.SIGINT)
        log, _ = launch.communicate(timeout=30)
    assert launch.returncode == 0, log
    return [(r.topic, r.log_time_ns, r.message) for r in read_messages(out, decode=False)]


def test_two_lockstep_replays_record_identical_bytes(tmp_path: Path) -> None:
    source = tmp_path / "input.mcap"
    _input_recording(source)
    first = _replay_once(tmp_path, source, "first")
    second = _replay_once(tmp_path, source, "second")
    per_topic = lambda rows, topic: [(t, data) for tp, t, data in rows if tp == topic]  # noqa: E731
    for topic in ("/out/smoothed", "/out/smoothed2"):
        a, b = per_topic(first, topic), per_topic(second, topic)
        assert len(a) == 300 - len([i for i in range(300) if i % 97 == 5])  # every fix but the NaN ones
        assert a == b
    # outputs are stamped with recorded time, not wall time
    assert first[0][1] >= 1_700_000_000_000_000_000
