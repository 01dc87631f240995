"""Up-front output checks: an unwritable folder or a full disk fails before the work."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections import namedtuple
from pathlib import Path

import pytest

from cftraj.errors import CftrajError
from cftraj.io import check_writable

Usage = namedtuple("Usage", "total used free")


def test_enough_space_passes_and_creates_nothing(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(shutil, "disk_usage", lambda p: Usage(10**9, 10**9 - 5_000_000, 5_000_000))
    target = tmp_path / "new" / "deeper" / "file.json"
    check_writable(target, need_bytes=5_000_000)  # exactly what is free
    assert not (tmp_path / "new").exists()  # a check, not a side effect
    with pytest.raises(CftrajError, match="5 MB are free"):
        check_writable(target, need_bytes=5_000_001)


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX permissions")
@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_atomic_outputs_follow_the_umask(tmp_path: Path, umask: int, mode: int) -> None:
    import os

    from cftraj.io import atomic_path, write_json_atomic

    old = os.umask(umask)
    try:
        with atomic_path(tmp_path / "a.txt") as tmp:
            tmp.write_text("x")
        write_json_atomic(tmp_path / "b.json", {"k": 1})
    finally:
        os.umask(old)
    for name in ("a.txt", "b.json"):
        assert (tmp_path / name).stat().st_mode & 0o777 == mode


def test_full_disk_is_refused_with_sizes(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(shutil, "disk_usage", lambda p: Usage(10**9, 10**9 - 5_000_000, 5_000_000))
    with pytest.raises(CftrajError, match=r"needs about 80 MB but only 5 MB are free"):
        check_writable(tmp_path / "out" / "x.json", 80_000_000, "the data")
    check_writable(tmp_path / "out" / "x.json", 4_000_000, "the data")


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--clips", "8", "--out", "{out}"],
        ["prepare", "ngsim", "--input", "{inp}", "--out", "{out}"],
        ["train", "v-lstm", "--dataset", "ethucy", "--data-dir", "{inp}", "--out", "{out}"],
        ["benchmark", "--dataset", "ethucy", "--data-dir", "{inp}", "--out", "{out}"],
    ],
    ids=["simulate", "prepare", "train", "benchmark"],
)
def test_long_commands_check_free_space_first(
    argv: list[str], tmp_path: Path, monkeypatch, capsys
) -> None:
    from cftraj.cli import main

    inp = tmp_path / "input.txt"
    inp.write_text("x" * 1000)
    out = tmp_path / "out"
    monkeypatch.setattr(shutil, "disk_usage", lambda p: Usage(10**9, 10**9 - 100, 100))
    rc = main([a.format(out=out, inp=inp) for a in argv])
    assert rc == 2
    assert "are free on" in capsys.readouterr().err
    assert not out.exists()


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cftraj", *args], capture_output=True, text=True, timeout=120
    )


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX permissions")
def test_unwritable_output_is_refused_before_simulating(tmp_path: Path) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if shutil.os.access(locked, shutil.os.W_OK):  # running as root: permissions ignored
            pytest.skip("permissions are not enforced for this user")
        proc = _cli("simulate", "--out", str(locked / "data"), "--clips", "8")
        assert proc.returncode != 0
        assert "not writable" in proc.stderr
        assert not (locked / "data").exists()
    finally:
        locked.chmod(0o700)


def test_stale_temporaries_of_dead_writers_are_removed(tmp_path: Path) -> None:
    import os
    import subprocess
    import sys

    from cftraj.io import atomic_path, remove_stale_temporaries

    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    )
    dead_pid = int(dead.stdout)
    (tmp_path / "runs").mkdir()
    stale = tmp_path / "runs" / f".run-00001.parquet.pid{dead_pid}.ab_c9xyz.tmp"
    stale.write_bytes(b"half")
    live = tmp_path / f".manifest.json.pid{os.getppid()}.q1w2e3r4.tmp"  # a live writer
    live.write_bytes(b"busy")
    unrelated = tmp_path / ".notes.tmp"
    unrelated.write_bytes(b"mine")
    with atomic_path(tmp_path / "result.json") as mine:  # this process's own
        mine.write_text("{}")
        assert remove_stale_temporaries(tmp_path) == [stale]
        assert mine.exists()
    assert not stale.exists() and live.exists() and unrelated.exists()
    assert (tmp_path / "result.json").read_text() == "{}"
    assert remove_stale_temporaries(tmp_path / "missing") == []


# -- output paths: nothing but a regular file is ever replaced ------------------------------


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX FIFOs and links")
def test_outputs_that_renaming_would_destroy_are_refused(tmp_path: Path) -> None:
    import os
    import stat

    from cftraj.io import atomic_path, check_output_file

    fifo = tmp_path / "out.fifo"
    os.mkfifo(fifo)
    target = tmp_path / "precious.csv"
    target.write_text("keep me\n")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    folder = tmp_path / "a-folder"
    folder.mkdir()
    cases = {
        fifo: "is a FIFO",
        link: "is a symbolic link",
        folder: "is a folder",
        Path("/dev/null"): "is a device, not a regular file",
    }
    for path, words in cases.items():
        with pytest.raises(CftrajError, match=words):
            check_output_file(path)
        with pytest.raises(CftrajError, match=words):
            with atomic_path(path) as tmp:  # the writer refuses too, before writing
                tmp.write_text("lost")
    assert stat.S_ISFIFO(fifo.lstat().st_mode) and link.is_symlink()
    assert target.read_text() == "keep me\n" and stat.S_ISCHR(os.stat("/dev/null").st_mode)
    assert not list(tmp_path.glob(".*.tmp"))


def test_output_equal_to_an_input_is_refused(tmp_path: Path) -> None:
    from cftraj.io import check_output_file

    data = tmp_path / "tracks.csv"
    data.write_text("frame,agent_id,x,y\n")
    (tmp_path / "sub").mkdir()
    for spelling in (data, tmp_path / "sub" / ".." / "tracks.csv"):
        with pytest.raises(CftrajError, match=r"is the input file .*tracks\.csv"):
            check_output_file(spelling, inputs=[data])
    check_output_file(tmp_path / "pred.csv", inputs=[data])
    assert data.read_text() == "frame,agent_id,x,y\n"


def test_an_output_inside_an_input_folder_is_refused_under_any_spelling(tmp_path: Path) -> None:
    from cftraj.io import check_not_an_input, check_output_file, check_output_folder

    run = tmp_path / "run"
    (run / "logs").mkdir(parents=True)
    weights = run / "model.safetensors"
    weights.write_bytes(b"weights")
    (tmp_path / "alias").symlink_to(run)
    os.link(weights, tmp_path / "hardlink.bin")
    spellings = [
        weights,  # the input's own file
        run / "logs" / "new.png",  # a new file inside it
        tmp_path / "alias" / "model.safetensors",  # through a symbolic link
        tmp_path / "x" / ".." / "run" / "metrics.csv",  # through ..
        tmp_path / "hardlink.bin",  # the same file under another name
    ]
    for spelling in spellings:
        with pytest.raises(CftrajError, match="input folder .*run.*replace what it reads"):
            check_output_file(spelling, inputs=[None, run])
    with pytest.raises(CftrajError, match="is the input folder"):
        check_output_folder(tmp_path / "alias", inputs=[run])
    check_output_folder(run / "bench", inputs=[run])  # new files beside the inputs
    check_not_an_input(tmp_path / "elsewhere.json", [run, weights])  # fine
    check_output_folder(tmp_path / "runs2", inputs=[run])  # a sibling is fine
    assert weights.read_bytes() == b"weights"


def test_output_file_paths_checked_before_the_work(tmp_path: Path) -> None:
    from cftraj.io import check_output_file

    afile = tmp_path / "a-file.txt"
    afile.write_text("x")
    with pytest.raises(CftrajError, match=r"a-file\.txt is a file|a-file\.txt is not a folder"):
        check_output_file(afile / "deeper" / "r.json")
    if Path("/proc/self").exists():
        with pytest.raises(CftrajError, match="cannot write in /proc"):
            check_output_file("/proc/cftraj-out.json")
    # Missing folders are fine (created when writing), and the check creates nothing.
    check_output_file(tmp_path / "new" / "deeper" / "r.json")
    assert not (tmp_path / "new").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["a-file.txt"]


def test_output_folder_that_is_a_file_is_refused(tmp_path: Path) -> None:
    from cftraj.io import check_output_folder

    afile = tmp_path / "a-file.txt"
    afile.write_text("x")
    with pytest.raises(CftrajError, match=r"is a file, not a folder"):
        check_output_folder(afile)
    with pytest.raises(CftrajError, match=r"a-file\.txt is a file, not a folder"):
        check_output_folder(afile / "run")
    check_output_folder(tmp_path / "new" / "run")
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--clips", "8", "--out", "{file}"],
        ["prepare", "ngsim", "--input", "{inp}", "--out", "{file}"],
        ["train", "v-lstm", "--dataset", "toy", "--data-dir", "{inp}", "--out", "{file}"],
        ["benchmark", "--dataset", "toy", "--data-dir", "{inp}", "--out", "{file}"],
        ["predict", "--checkpoint", "{run}", "--input", "{csv}", "--dt", "0.4", "--out", "{fifo}"],
        ["predict", "--checkpoint", "{run}", "--input", "{csv}", "--dt", "0.4", "--out", "{csv}"],
        ["evaluate", "--model", "cv", "--dataset", "toy", "--data-dir", "{inp}", "--out", "{d}"],
    ],
    ids=["simulate", "prepare", "train", "benchmark", "predict-fifo", "predict-input", "evaluate"],
)
def test_commands_refuse_bad_outputs_in_one_line(
    argv: list[str], tmp_path: Path, toy_dataset, vlstm_run: Path, capsys
) -> None:
    import os

    from cftraj.cli import main

    from .conftest import toy_scene

    inp = tmp_path / "input.txt"
    inp.write_text("x" * 1000)
    csv = tmp_path / "tracks.csv"
    toy_scene(7).to_csv(csv, index=False)
    tracks = csv.read_text()
    afile = tmp_path / "a-file.txt"
    afile.write_text("not a folder")
    fifo = tmp_path / "out.fifo"
    os.mkfifo(fifo)
    folder = tmp_path / "a-folder"
    folder.mkdir()
    capsys.readouterr()
    names = {"file": afile, "inp": inp, "fifo": fifo, "d": folder, "run": vlstm_run, "csv": csv}
    rc = main([a.format(**names) for a in argv])
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("cftraj: error: "), err
    assert "ADE" not in captured.out  # refused before the work, not after it
    assert afile.read_text() == "not a folder" and csv.read_text() == tracks
    assert fifo.is_fifo() and folder.is_dir()


def test_folder_lock_refuses_a_second_writer(tmp_path: Path) -> None:
    from cftraj.io import LOCK_FILE, folder_lock

    run = tmp_path / "runs" / "a"
    with folder_lock(run, "a training run") as held:
        assert held == run and (run / LOCK_FILE).read_text() == str(os.getpid())
        with pytest.raises(CftrajError, match=rf"{run}: process {os.getpid()} is already writing"):
            with folder_lock(run, "a training run"):
                pass
        # Another process is refused too, with the holder named.
        code = (
            "import sys; from cftraj.io import folder_lock\n"
            "from cftraj.errors import CftrajError\n"
            "try:\n    folder_lock(sys.argv[1]).__enter__()\n"
            "except CftrajError as e:\n    print(e); sys.exit(3)\n"
        )
        child = subprocess.run(
            [sys.executable, "-c", code, str(run)], capture_output=True, text=True, check=False
        )
        assert child.returncode == 3 and f"process {os.getpid()}" in child.stdout
        (run / "config.yaml").write_text("x")
    # Released: the lock file is gone, what was written stays, and it can be held again.
    assert sorted(p.name for p in run.iterdir()) == ["config.yaml"]
    with folder_lock(run):
        pass
    assert (run / "config.yaml").is_file()


def test_folder_lock_leaves_no_folder_it_created_empty(tmp_path: Path) -> None:
    from cftraj.io import folder_lock

    with pytest.raises(ValueError, match="failed start"):
        with folder_lock(tmp_path / "new"):
            raise ValueError("failed start")
    assert not (tmp_path / "new").exists()
    (tmp_path / "file").write_text("x")
    with pytest.raises(CftrajError, match="is a file, not a folder"):
        with folder_lock(tmp_path / "file" / "run"):
            pass


def test_a_killed_holder_leaves_no_stale_lock(tmp_path: Path) -> None:
    from cftraj.io import folder_lock

    code = (
        "import os, sys; from cftraj.io import folder_lock\n"
        "folder_lock(sys.argv[1]).__enter__(); os._exit(9)\n"  # dies holding it
    )
    child = subprocess.run([sys.executable, "-c", code, str(tmp_path)], check=False)
    assert child.returncode == 9
    with folder_lock(tmp_path):
        pass
