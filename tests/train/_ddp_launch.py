"""``cftraj`` with the test suite's toy dataset registered: a script, because DDP's
launcher starts the other processes by running this same command line again."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from cftraj.cli import main  # noqa: E402
from cftraj.data import registry  # noqa: E402
from tests.conftest import TOY  # noqa: E402

registry.DATASETS["toy"] = TOY
sys.exit(main(sys.argv[1:]))
