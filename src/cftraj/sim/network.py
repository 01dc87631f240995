"""Road networks as plain XML (nodes and edges) compiled by ``netconvert``.

Networks are generated per simulation run from a few numbers (lanes, lengths, speed
limits, junction types), written as SUMO's plain ``.nod.xml`` / ``.edg.xml`` and turned
into a ``.net.xml`` by ``netconvert`` called with an argument list.  Nothing binary is
committed.  Coordinates are metres; a run's whole network is rotated by a random angle so
that headings cover every direction.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from xml.sax.saxutils import quoteattr

from cftraj.sim.sumo import run_tool

Point = tuple[float, float]


@dataclass(frozen=True)
class Node:
    """A junction or geometry node; ``type`` is a SUMO node type (``priority``,
    ``right_before_left``...)."""

    id: str
    x: float
    y: float
    type: str = "priority"


@dataclass(frozen=True)
class Edge:
    """A directed road from ``src`` to ``dst`` with ``lanes`` lanes.

    ``shape`` holds inner geometry points (metres); ``priority`` decides right of way at
    ``priority`` junctions (higher wins); ``road`` is ``highway`` or ``local``, recorded
    with each trajectory.
    """

    id: str
    src: str
    dst: str
    lanes: int
    speed: float
    priority: int = 1
    shape: tuple[Point, ...] = ()
    road: str = "local"


@dataclass(frozen=True)
class NetworkSpec:
    """Nodes and edges plus the ``netconvert`` switches they need."""

    nodes: tuple[Node, ...]
    edges: tuple[Edge, ...]
    opposites: bool = False
    lane_width: float = 3.2
    extra_args: tuple[str, ...] = field(default=())

    def edge(self, edge_id: str) -> Edge:
        for e in self.edges:
            if e.id == edge_id:
                return e
        raise KeyError(edge_id)

    def rotated(self, angle: float) -> NetworkSpec:
        """The same network rotated by ``angle`` radians counter-clockwise about (0, 0)."""
        c, s = math.cos(angle), math.sin(angle)

        def rot(p: Point) -> Point:
            return (c * p[0] - s * p[1], s * p[0] + c * p[1])

        nodes = tuple(replace(n, x=rot((n.x, n.y))[0], y=rot((n.x, n.y))[1]) for n in self.nodes)
        edges = tuple(replace(e, shape=tuple(rot(p) for p in e.shape)) for e in self.edges)
        return replace(self, nodes=nodes, edges=edges)


def _shape_attr(edge: Edge, nodes: dict[str, Node]) -> str:
    if not edge.shape:
        return ""
    a, b = nodes[edge.src], nodes[edge.dst]
    pts = [(a.x, a.y), *edge.shape, (b.x, b.y)]
    return " shape=" + quoteattr(" ".join(f"{x:.3f},{y:.3f}" for x, y in pts))


def write_plain_xml(spec: NetworkSpec, folder: Path, name: str = "net") -> tuple[Path, Path]:
    """Write ``<name>.nod.xml`` and ``<name>.edg.xml``; returns their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    nod, edg = folder / f"{name}.nod.xml", folder / f"{name}.edg.xml"
    lines = ["<nodes>"]
    for n in spec.nodes:
        lines.append(
            f'  <node id={quoteattr(n.id)} x="{n.x:.3f}" y="{n.y:.3f}" type={quoteattr(n.type)}/>'
        )
    lines.append("</nodes>")
    nod.write_text("\n".join(lines) + "\n")
    by_id = {n.id: n for n in spec.nodes}
    lines = ["<edges>"]
    for e in spec.edges:
        lines.append(
            f"  <edge id={quoteattr(e.id)} from={quoteattr(e.src)} to={quoteattr(e.dst)} "
            f'numLanes="{e.lanes}" speed="{e.speed:.3f}" priority="{e.priority}"'
            f"{_shape_attr(e, by_id)}/>"
        )
    lines.append("</edges>")
    edg.write_text("\n".join(lines) + "\n")
    return nod, edg


def netconvert_args(spec: NetworkSpec, nod: Path, edg: Path, out: Path) -> list[str]:
    """The ``netconvert`` argument list that compiles ``spec``."""
    args = [
        "--node-files",
        str(nod),
        "--edge-files",
        str(edg),
        "--output-file",
        str(out),
        "--default.lanewidth",
        f"{spec.lane_width:.2f}",
        "--no-turnarounds",
        "true",
        # Keep the generated coordinates (no shift to a positive quadrant).
        "--offset.disable-normalization",
        "true",
        "--junctions.corner-detail",
        "5",
        "--no-warnings",
        "true",
    ]
    if spec.opposites:
        # Equal lengths keep a vehicle's position continuous when it moves onto the
        # oncoming lane of a curved road (inner and outer lanes differ in length).
        args += ["--opposites.guess", "true", "--opposites.guess.fix-lengths", "true"]
    return [*args, *spec.extra_args]


def build_network(spec: NetworkSpec, folder: Path, name: str = "net") -> Path:
    """Compile ``spec`` into ``folder/<name>.net.xml`` with ``netconvert``."""
    nod, edg = write_plain_xml(spec, folder, name)
    out = folder / f"{name}.net.xml"
    run_tool("netconvert", netconvert_args(spec, nod, edg, out), where=f"network {name}")
    return out


def wave(amplitude: float, period: float, phase: float) -> Callable[[float], Point]:
    """A smooth road centreline ``x -> (x, y(x))`` with ``y = A (sin(2 pi x / P + phi) -
    sin(phi))``: tangents are continuous everywhere, so edges cut from it meet at nodes
    without kinks (a kink makes SUMO's heading jump at the node)."""

    def at(x: float) -> Point:
        return (x, amplitude * (math.sin(2 * math.pi * x / period + phase) - math.sin(phase)))

    return at


def sample_between(
    curve: Callable[[float], Point], x0: float, x1: float, step: float = 25.0
) -> tuple[Point, ...]:
    """Inner points of ``curve`` strictly between ``x0`` and ``x1``, about ``step`` apart."""
    n = max(1, int(math.ceil(abs(x1 - x0) / step)))
    return tuple(curve(x0 + (x1 - x0) * k / n) for k in range(1, n))


def reverse_shape(shape: Sequence[Point]) -> tuple[Point, ...]:
    return tuple(reversed(tuple(shape)))
