"""Draw a graph: nodes as boxes, topics as edges labelled with topic and type (Mermaid or Graphviz)."""

from __future__ import annotations

from agrigraph.graph import Graph


def _edges(graph: Graph) -> list[tuple[str, str, str, str]]:
    """``(source, target, topic, type)`` for every wired topic (``external`` sources are 'external')."""
    producers: dict[str, list[str]] = {}
    for node in graph.nodes:
        for topic in node.outputs.values():
            producers.setdefault(topic, []).append(node.id)
    edges = []
    for node in graph.nodes:
        for port, topic in node.inputs.items():
            for source in producers.get(topic, ["external"]):
                edges.append((source, node.id, topic, node.input_types[port]))
    return edges


def _short(typename: str) -> str:
    return typename.split("/")[-1]


def to_mermaid(graph: Graph) -> str:
    """Mermaid ``flowchart`` text."""
    lines = ["flowchart LR"]
    for node in graph.nodes:
        host = f"<br/><i>@{node.host}</i>" if node.host else ""
        lines.append(f'  {node.id.replace("-", "_")}["{node.id}<br/><small>{node.module}</small>{host}"]')
    if any(src == "external" for src, *_ in _edges(graph)):
        lines.append('  external(("external"))')
    for src, dst, topic, typename in _edges(graph):
        lines.append(f'  {src.replace("-", "_")} -- "{topic}<br/>{_short(typename)}" --> {dst.replace("-", "_")}')
    return "\n".join(lines)


def to_dot(graph: Graph) -> str:
    """Graphviz ``digraph`` text."""
    lines = [f'digraph "{graph.name}" {{', "  rankdir=LR;", "  node [shape=box];"]
    for node in graph.nodes:
        host = f"\\n@{node.host}" if node.host else ""
        lines.append(f'  "{node.id}" [label="{node.id}\\n{node.module}{host}"];')
    for src, dst, topic, typename in _edges(graph):
        lines.append(f'  "{src}" -> "{dst}" [label="{topic}\\n{_short(typename)}"];')
    lines.append("}")
    return "\n".join(lines)
