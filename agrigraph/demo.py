"""``agrigraph demo``: the main job — launch the default scenario graph and record it."""

from __future__ import annotations

from pathlib import Path

from agrigraph.graph import load_graph
from agrigraph.launcher import Launcher, install_signal_handlers
from agrigraph.record import recording_summary

GRAPHS = Path(__file__).resolve().parent.parent / "graphs"
DEMO_GRAPH = GRAPHS / "demo_core.yaml"


def run_demo(output: Path, duration_s: float = 10.0, graph_file: Path = DEMO_GRAPH) -> int:
    """Launch the demo graph for ``duration_s``, record every topic to ``output``, print a summary."""
    graph = load_graph(graph_file)
    launcher = Launcher(graph, record=str(output))
    install_signal_handlers(launcher)
    code = launcher.run(duration_s=duration_s)
    summary = recording_summary(output)
    print(f"demo: graph {graph.name!r} ran {duration_s:.0f} s; recorded {summary['messages']} messages to {output}")
    for topic, info in sorted(summary["topics"].items()):
        print(f"  {topic:32s} {info['type']:40s} {info['count']:6d}")
    return code
