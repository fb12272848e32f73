"""The README quickstart works as written (node, harness test, graph check)."""

from __future__ import annotations

import re
import sys
from pathlib import Path

from agrigraph.graph import check_graph

README = Path(__file__).resolve().parents[2] / "README.md"


def test_quickstart_node_graph_and_harness(tmp_path: Path, monkeypatch) -> None:
    text = README.read_text()
    node_code, harness_code = re.findall(r"```python\n(.*?)```", text, re.S)[:2]
    graph_text = re.findall(r"```yaml\n(.*?)```", text, re.S)[0]
    pkg = tmp_path / "my_nodes"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "greeter.py").write_text(node_code)
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("my_nodes", None)
    exec(compile("from my_nodes.greeter import Greeter\n" + harness_code, "README", "exec"), {})
    graph, problems = check_graph("my_graph.yaml", graph_text)
    assert problems == [] and graph is not None
    assert graph.topics()["/hello"] == "std_msgs/msg/String"
