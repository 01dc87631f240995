"""benchmarks/qa/bad_inputs.py: the verdict of each run, from its exit code and stderr."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests._benchmarks import load_benchmark

bad = load_benchmark("bad_inputs")


def result(rc: int | None, err: str = "", out: str = "", **kw: bool) -> object:
    return bad.Result(rc=rc, stdout=out, stderr=err, seconds=1.0, **kw)


@pytest.mark.parametrize(
    ("expect", "res", "verdict"),
    [
        ("error", result(2, "cftraj: error: x.csv: line 3: frame 7 is off\n"), "ok"),
        ("error", result(0), "silent bad output"),
        ("error", result(1, "Traceback (most recent call last):\nTypeError: arg\n"), "traceback"),
        (
            "error",
            result(2, "/torch/x.py:5: UserWarning: w\ncftraj: error: e\n"),
            "unclear message",
        ),
        ("error", result(2, "cftraj: error: value np.float64(-1.0)\n"), "unclear message"),
        ("error", result(2, "cftraj: error: no such file\n"), "unclear message"),  # pattern
        ("warn", result(0, "cftraj: warning: f: the agents move at 1,200 m/s\n"), "ok"),
        ("warn", result(0), "silent bad output"),
        ("ok", result(2, "cftraj: error: refused\n"), "refused"),
        ("error", result(None, timed_out=True), "blow-up"),
        ("interrupt", result(130, "cftraj: interrupted\n", interrupted=True), "ok"),
        ("interrupt", result(1, "", interrupted=True), "wrong exit"),
        ("interrupt", result(0, "", interrupted=False), "wrong exit"),
    ],
)
def test_verdicts(expect: str, res: object, verdict: str) -> None:
    case = bad.Case("1", "case", [], expect=expect, pattern="line|m/s|refused|e$|np")
    if "no such file" in res.stderr:
        case.pattern = "folder"
    assert bad.judge(case, res)[0] == verdict


def test_a_replaced_fifo_is_data_lost_whatever_the_exit(tmp_path: Path) -> None:
    fifo = tmp_path / "f"
    fifo.write_text("a regular file now")
    case = bad.Case("5", "fifo", [], check=bad.unchanged(fifo, b"", "fifo"))
    assert bad.judge(case, result(0)) == ("data lost", "the FIFO was replaced")
