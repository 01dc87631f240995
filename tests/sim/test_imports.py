"""Imports point downward: the generator writes through the dataset format, the loader
reads through it, neither imports the other, and the simulation workers stay torch-free."""

from __future__ import annotations

import subprocess
import sys

from cftraj.data import synthetic
from cftraj.data import synthetic_format as fmt
from cftraj.sim import clips, drivers, scenarios
from tests._imports import SRC, imports_of, statements_of

#: What the generator may import besides its own submodules.
SIM_MAY_IMPORT = {
    "cftraj.cluster",  # torch-free: Ray tasks, imported only with --ray
    "cftraj.data.synthetic_format",
    "cftraj.errors",
    "cftraj.geometry",
    "cftraj.io",
    "cftraj.version",
}
DATA_MAY_NOT_IMPORT = (
    "cftraj.sim",
    "cftraj.models",
    "cftraj.train",
    "cftraj.bench",
    "cftraj.commands",
)


def test_the_generator_imports_only_the_format_and_the_core() -> None:
    for path in sorted((SRC / "sim").glob("*.py")):
        for module in imports_of(path):
            ok = module in SIM_MAY_IMPORT or module.startswith("cftraj.sim.")
            assert ok, f"{path.name} imports {module}"


def test_no_submodule_imports_its_package() -> None:
    # Submodules import each other directly, so cftraj.sim's re-exports make no cycle.
    for path in sorted((SRC / "sim").glob("*.py")):
        if path.name != "__init__.py":
            assert all(m != "cftraj.sim" for m, _ in statements_of(path)), path.name


def test_data_does_not_import_the_generator_or_anything_above_it() -> None:
    # The synthetic loader and format among them: reading a dataset needs no generator.
    for path in sorted((SRC / "data").rglob("*.py")):
        for module in imports_of(path):
            bad = any(module == m or module.startswith(m + ".") for m in DATA_MAY_NOT_IMPORT)
            assert not bad, f"{path.relative_to(SRC)} imports {module}"


def test_the_workers_are_torch_free() -> None:
    # A pool worker imports the module of generate_run (and the package above it).
    code = (
        "import sys, cftraj.sim, cftraj.sim.generate, cftraj.data.synthetic_format; "
        "print(sorted(m for m in sys.modules if m == 'torch' or m.startswith('torch.')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=SRC.parent
    )
    assert out.stdout.strip() == "[]"


def test_one_definition_of_the_clip_geometry() -> None:
    assert (clips.CLIP_FRAMES, clips.OBS_FRAME) == (fmt.CLIP_FRAMES, fmt.OBS_FRAME)
    assert (clips.HISTORY_FRAMES, clips.FUTURE_FRAMES) == (fmt.HISTORY_FRAMES, fmt.FUTURE_FRAMES)
    assert drivers.STEP_LENGTH == fmt.DT == synthetic.DT
    assert scenarios.SCENARIOS is fmt.SCENARIOS is synthetic.SPLITS
    assert synthetic.SPEC is fmt.SPEC
