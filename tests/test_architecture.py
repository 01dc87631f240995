"""The layers of docs/architecture.md: imports run one way, and there is no cycle.

Every import statement counts, those inside functions too; only those under
``if TYPE_CHECKING:`` do not.
"""

from __future__ import annotations

from tests._imports import import_graph

#: Lowest first; a module may import modules of its own layer or below.
LAYERS: tuple[tuple[str, ...], ...] = (
    (
        "cftraj.version",
        "cftraj.errors",
        "cftraj.io",
        "cftraj.config",
        "cftraj.geometry",
        "cftraj.progress",
        "cftraj.sampling_options",
    ),
    ("cftraj.graph", "cftraj.losses", "cftraj.metrics"),
    ("cftraj.data", "cftraj.env", "cftraj.provenance", "cftraj.results"),
    ("cftraj.models", "cftraj.sim"),
    ("cftraj.train", "cftraj.evaluate", "cftraj.predict"),
    ("cftraj.viz",),
    ("cftraj.bench",),
    ("cftraj.commands", "cftraj.cli", "cftraj.__main__", "cftraj"),
)

Graph = dict[str, set[str]]


def layer_of(module: str) -> int:
    """Index in :data:`LAYERS` of the longest prefix that names ``module``'s package."""
    best, rank = -1, None
    for i, prefixes in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best:
                best, rank = len(p), i
    assert rank is not None, f"{module} is in no layer: add it to LAYERS"
    return rank


def upward_imports(graph: Graph) -> list[str]:
    return [
        f"{m} (layer {layer_of(m)}) imports {t} (layer {layer_of(t)})"
        for m, targets in sorted(graph.items())
        for t in sorted(targets)
        if layer_of(t) > layer_of(m)
    ]


def find_cycle(graph: Graph) -> list[str] | None:
    """One import cycle as a path ``a -> b -> ... -> a``, or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for t in sorted(graph.get(m, ())):
            if state.get(t) == 1:
                return path[path.index(t) :] + [t]
            if t not in state and (cycle := visit(t)):
                return cycle
        path.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (cycle := visit(m)):
            return cycle
    return None


def test_every_import_points_to_the_same_layer_or_below() -> None:
    wrong = upward_imports(import_graph())
    assert not wrong, "\n".join(wrong)


def test_no_import_cycle() -> None:
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_the_checks_catch_what_they_guard_against() -> None:
    # The two checks above must fail on graphs that have the problems.
    cyclic = {"cftraj.models.a": {"cftraj.models.b"}, "cftraj.models.b": {"cftraj.models.a"}}
    assert find_cycle(cyclic) == ["cftraj.models.a", "cftraj.models.b", "cftraj.models.a"]
    assert find_cycle({"cftraj.models.a": {"cftraj.models.b"}, "cftraj.models.b": set()}) is None
    upward = {"cftraj.data.windows": {"cftraj.models.social"}}
    assert upward_imports(upward) == [
        "cftraj.data.windows (layer 2) imports cftraj.models.social (layer 3)"
    ]
    assert not upward_imports({"cftraj.models.social": {"cftraj.data.windows"}})
