"""The layers of docs/architecture.md: imports run one way, and there is no cycle.

Every import statement counts, those inside functions too; only those under
``if TYPE_CHECKING:`` do not.
"""

from __future__ import annotations

import ast

from cftraj.sampling import OLD_KEYS
from tests._imports import SRC, import_graph, module_name

#: Lowest first; a module may import modules of its own layer or below.
LAYERS: tuple[tuple[str, ...], ...] = (
    (
        "cftraj.version",
        "cftraj.errors",
        "cftraj.io",
        "cftraj.config",
        "cftraj.geometry",
        "cftraj.progress",
        "cftraj.sampling",
        "cftraj.cluster",
        "cftraj.runtime",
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


# -- who sets a predictor's sampling ---------------------------------------------------

#: The modules that may set a predictor's sampling config: the config's own module
#: (``configure``, ``update``) and the evaluation that applies the command line's flags.
SAMPLING_SETTERS = {"cftraj.sampling", "cftraj.evaluate"}
#: Attributes that are a predictor's sampling: its config, and the model-config fields
#: the settings once were.
SAMPLING_ATTRS = {"sampling", *OLD_KEYS, "joint_select"}
BENCHMARKS = SRC.parents[1] / "benchmarks"


def sampling_assignments(source: str) -> list[str]:
    """Where ``source`` assigns a sampling attribute: ``x.sampling = ...``,
    ``x.sampling.samples = ...``, ``x.eval_samples = ...`` (and ``+=``), or the same
    through ``setattr`` / ``object.__setattr__`` with the name as a literal."""
    found = []
    for node in ast.walk(ast.parse(source)):
        targets: list[ast.expr] = []
        if isinstance(node, ast.Assign):
            targets = node.targets
        elif isinstance(node, (ast.AugAssign, ast.AnnAssign)):
            targets = [node.target]
        for target in targets:
            for t in target.elts if isinstance(target, ast.Tuple) else [target]:
                chain = t
                while isinstance(chain, ast.Attribute):
                    if chain.attr in SAMPLING_ATTRS:
                        found.append(f"line {node.lineno}: .{chain.attr} assigned")
                        break
                    chain = chain.value
        if isinstance(node, ast.Call) and node.args[1:]:
            func = node.func
            name = func.id if isinstance(func, ast.Name) else getattr(func, "attr", "")
            attr = node.args[1]
            if name in ("setattr", "__setattr__") and isinstance(attr, ast.Constant):
                if attr.value in SAMPLING_ATTRS:
                    found.append(f"line {node.lineno}: {name}(..., {attr.value!r})")
    return found


def test_only_the_sampling_config_and_evaluate_set_a_predictors_sampling() -> None:
    paths = [*SRC.rglob("*.py"), *BENCHMARKS.rglob("*.py")]
    wrong = []
    for path in paths:
        where = module_name(path) if SRC in path.parents else str(path.relative_to(BENCHMARKS))
        if where in SAMPLING_SETTERS:
            continue
        wrong += [f"{where} {hit}" for hit in sampling_assignments(path.read_text())]
    assert not wrong, "set them with cftraj.sampling.update:\n" + "\n".join(wrong)


def test_the_sampling_check_catches_each_way_of_setting() -> None:
    bad = (
        "model.sampling = s\n"
        "model.sampling.samples = 3\n"
        "cfg.eval_samples = 0\n"
        "cfg.joint_samples, cfg.eval_samples = 0, 0\n"
        "setattr(predictor.config, 'joint_spread', 1.0)\n"
        "object.__setattr__(p, 'sampling', s)\n"
    )
    assert len(sampling_assignments(bad)) == 7  # the tuple assigns two
    fine = "sampling = SamplingConfig()\nupdate(p, samples=3)\nx = p.sampling.samples\n"
    assert sampling_assignments(fine) == []


# -- functions that fit on a screen ----------------------------------------------------

#: The longest a function in src/ may be, ``def`` line to last line.
MAX_FUNCTION_LINES = 100


def long_functions(source: str, limit: int = MAX_FUNCTION_LINES) -> list[str]:
    """``name (n lines, line L)`` of every function in ``source`` longer than ``limit``."""
    return [
        f"{node.name} ({node.end_lineno - node.lineno + 1} lines, line {node.lineno})"
        for node in ast.walk(ast.parse(source))
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
        and node.end_lineno is not None
        and node.end_lineno - node.lineno + 1 > limit
    ]


def test_no_function_in_src_is_longer_than_a_screen() -> None:
    wrong = [
        f"{module_name(path)}.{hit}"
        for path in sorted(SRC.rglob("*.py"))
        for hit in long_functions(path.read_text())
    ]
    assert not wrong, "cut into named steps:\n" + "\n".join(wrong)
    assert long_functions("def f():\n" + "    x = 1\n" * 100) == ["f (101 lines, line 1)"]
