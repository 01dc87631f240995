"""Bad input through the CLI: every class of the hostile-user probe, one verdict each.

    python benchmarks/qa/bad_inputs.py --workdir /tmp/cftraj-bad [--ethucy ../shared/data/ethucy]
        [--only 1,5,12] [--timeout 180] [--mem-gb 4] [--json results.json]

It builds each bad input in a scratch folder (``--workdir``; wiped first unless
``--keep``), runs ``python -m cftraj ...`` on it in a subprocess of its own process
group (with a timeout and an address-space limit), and prints one row per case: the
class (the numbers of the issue "Bad input, round two"), the exit code, the first line
of stderr and a verdict:

* ``ok``: what the case expects: exit 2 with one clear ``cftraj: error: ...`` line
  (matching the case's pattern where it has one), or the documented behaviour (a
  ``cftraj: warning:`` plus a correct result, a result equal to the clean input's,
  130 and ``cftraj: interrupted`` after Ctrl-C);
* ``traceback``: a Python traceback, or an exit code other than 0, 2 and 130;
* ``silent bad output``: exit 0 where the input is wrong (or without the warning the
  case needs);
* ``data lost``: an input, a FIFO, a symbolic link or a device named by ``--out`` is
  no longer what it was;
* ``unclear message``: exit 2, but the message is more than one line, or does not say
  what is wrong (the case's pattern), or holds NUL bytes or numpy reprs;
* ``late error``: the error about ``--out`` comes after the work (its results printed);
* ``refused``: a clean request (a relative path to the same data, a missing output
  folder) was refused;
* ``blow-up``: killed by the timeout or the memory limit;
* ``wrong exit``: Ctrl-C did not end in 130 and one line;
* ``orphans``: a process of the command (or its temporary folder) outlived it after its
  parent alone was killed.

Classes 15 to 20 are those of the issue "Bad input, round three": outputs inside what a
command reads (15), a finished run of another model (16), tracebacks on large or odd
requests (17), runaway planning (18), orphaned workers (19) and the smaller things a
user meets (20).

The device case (``--out /dev/null``) runs only where ``cftraj.io.check_output_file``
exists and refuses ``/dev/null`` without writing (checked first, in a subprocess): the
unfixed code would replace the device.  Afterwards it asserts the device is still a
character device.  FIFOs and symbolic links are made in the scratch folder.

Set-up (a few minutes on two cores): a V-LSTM trained for 2 steps on ETH/UCY zara1
(the model of the predict/evaluate/model.json cases), a small synthetic NGSIM text
file, and the reference evaluation of the clean zara1 file.  The totals line (cases,
then the count per verdict) is what the README quotes; the exit status is 1 when any
case is not ``ok``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import signal
import stat
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
PY = [sys.executable, "-m", "cftraj"]
ZARA1 = "crowds_zara01"

VERDICTS = (
    "ok",
    "traceback",
    "silent bad output",
    "data lost",
    "unclear message",
    "late error",
    "refused",
    "blow-up",
    "wrong exit",
    "orphans",
)


@dataclass
class Result:
    rc: int | None
    stdout: str
    stderr: str
    seconds: float
    timed_out: bool = False
    interrupted: bool = False  # the SIGINT was sent while the command still ran


@dataclass
class Case:
    """One bad input: the command, what it should do and how to check the aftermath."""

    cls: str
    name: str
    argv: list[str]
    #: error | ok | warn | interrupt | killed (the check's verdict decides)
    expect: str = "error"
    #: regex the first stderr line must match (error) / a warning line (warn).
    pattern: str | None = None
    #: extra check after the run: returns (verdict, note) to override, or None.
    check: Callable[[Result], tuple[str, str] | None] | None = None
    #: interrupt: called with the process; True once Ctrl-C is due.
    ready: Callable[[subprocess.Popen, float], bool] | None = None
    cwd: Path | None = None
    timeout: float | None = None
    #: skip the run (with this verdict and note) when set by the set-up.
    skip: tuple[str, str] | None = None
    #: once ``ready``, send this signal to the command's process alone (not Ctrl-C to
    #: its group): its workers must go with it.
    kill_parent: int | None = None
    #: extra environment variables.
    env: dict[str, str] | None = None


@dataclass
class Row:
    case: Case
    verdict: str
    note: str
    result: Result | None = None
    extra: dict = field(default_factory=dict)


# -- running -------------------------------------------------------------------------------


def _limit(mem_bytes: int) -> Callable[[], None]:
    def preexec() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (mem_bytes, mem_bytes))
        # A shell without job control starts background jobs with SIGINT ignored, and
        # children inherit that: the command must see Ctrl-C as a terminal user's does.
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    return preexec


def run_cli(
    argv: list[str],
    *,
    timeout: float,
    mem_bytes: int,
    cwd: Path | None = None,
    ready: Callable[[subprocess.Popen, float], bool] | None = None,
    kill_parent: int | None = None,
    extra_env: dict[str, str] | None = None,
) -> Result:
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "COLUMNS": "200", **(extra_env or {})}
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [*PY, *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=cwd,
        env=env,
        start_new_session=True,
        preexec_fn=_limit(mem_bytes),
    )
    interrupted = False
    if ready is not None:
        # Ctrl-C in a terminal signals the whole foreground process group.
        while proc.poll() is None and time.perf_counter() - t0 < timeout:
            if ready(proc, t0):
                if kill_parent is not None:
                    os.kill(proc.pid, kill_parent)
                else:
                    os.killpg(proc.pid, signal.SIGINT)
                interrupted = True
                break
            time.sleep(0.05)
    try:
        out, err = proc.communicate(timeout=max(1.0, timeout - (time.perf_counter() - t0)))
        timed_out = False
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        timed_out = True
    return Result(
        rc=proc.returncode,
        stdout=out.decode("utf-8", "replace"),
        stderr=err.decode("utf-8", "replace"),
        seconds=time.perf_counter() - t0,
        timed_out=timed_out,
        interrupted=interrupted,
    )


def _lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.strip()]


def judge(case: Case, res: Result) -> tuple[str, str]:
    """The verdict of one run and a short note."""
    if case.check is not None:
        override = case.check(res)
        if override is not None and override[0] == "data lost":
            return override
    else:
        override = None
    err = _lines(res.stderr)
    first = err[0] if err else ""
    if case.expect == "killed":
        return override or ("ok", "")
    if res.timed_out:
        return "blow-up", f"killed after {res.seconds:.0f} s"
    if "Traceback (most recent call last)" in res.stderr or "MemoryError" in res.stderr:
        kind = [ln for ln in err if re.match(r"^\w+(Error|Exception|Interrupt)\b", ln)]
        if res.rc is not None and res.rc < 0 or "MemoryError" in res.stderr:
            if "MemoryError" in res.stderr or "can't allocate" in res.stderr:
                return "blow-up", (kind[-1] if kind else "out of memory")[:80]
        return "traceback", (kind[-1] if kind else first)[:80]
    if res.rc is not None and res.rc < 0:
        return "blow-up", f"killed by signal {-res.rc}"
    if case.expect == "interrupt":
        if not res.interrupted:
            return "wrong exit", "finished before Ctrl-C could be sent"
        if (
            res.rc == 130
            and err
            and err[-1] == "cftraj: interrupted"
            and all(ln.startswith("cftraj: ") for ln in err)
        ):
            return override or ("ok", f"{res.seconds:.0f} s")
        return "wrong exit", f"exit {res.rc}, stderr {len(err)} lines"
    if res.rc not in (0, 2):
        return "traceback", f"exit {res.rc}: {first[:60]}"
    if override is not None:
        return override
    if case.expect == "error":
        if res.rc == 0:
            return "silent bad output", "exit 0"
        own = [ln for ln in err if not ln.startswith("cftraj: warning: ")]
        if not own or not own[0].startswith("cftraj: error: "):
            return "unclear message", "first line is not cftraj: error:"
        if len(own) != 1:
            return "unclear message", f"{len(own)} stderr lines"
        if "\x00" in res.stderr or "np.float" in res.stderr or "np.int" in res.stderr:
            return "unclear message", "NUL bytes or a numpy repr in the message"
        if case.pattern and not re.search(case.pattern, own[0], re.IGNORECASE):
            return "unclear message", f"does not match /{case.pattern}/"
        return "ok", ""
    if case.expect in ("ok", "warn"):
        if res.rc != 0:
            return "refused", first[:80]
        if case.expect == "warn":
            warned = [ln for ln in err if ln.startswith("cftraj: warning: ")]
            if not warned or (
                case.pattern and not re.search(case.pattern, warned[0], re.IGNORECASE)
            ):
                return "silent bad output", "exit 0 without the unit warning"
        return "ok", ""
    raise ValueError(case.expect)


# -- inputs ----------------------------------------------------------------------------------


def write_eth_dir(
    work: Path, name: str, eth: Path, files: dict[str, bytes], keep: tuple[str, ...] = ()
) -> Path:
    """An ETH/UCY folder ``work/name``: ``files`` (``part/file.txt`` -> bytes) written,
    the files named in ``keep`` (or all, for ``keep=("*",)``) linked to the originals."""
    root = work / name
    for part in ("all_data", "train", "val"):
        (root / part).mkdir(parents=True, exist_ok=True)
        for f in sorted((eth / part).glob("*.txt")):
            rel = f"{part}/{f.name}"
            if rel in files or not (keep == ("*",) or rel in keep):
                continue
            target = root / rel
            if not target.exists():
                target.symlink_to(f)
    for rel, data in files.items():
        (root / rel).write_bytes(data)
    return root


def read_eth(eth: Path, rel: str) -> pd.DataFrame:
    return pd.read_csv(eth / rel, sep=r"\s+", header=None, names=["frame", "agent_id", "x", "y"])


def eth_text(df: pd.DataFrame) -> str:
    return "".join(
        f"{f:.1f}\t{a:.1f}\t{x:.2f}\t{y:.2f}\n"
        for f, a, x, y in df[["frame", "agent_id", "x", "y"]].itertuples(index=False)
    )


def stray_frame(df: pd.DataFrame, offset: int = 3) -> pd.DataFrame:
    """One row's frame id moved off the 10-id grid, in the middle of the file."""
    df = df.copy()
    i = len(df) // 2
    df.loc[i, "frame"] = df.loc[i, "frame"] + offset
    return df


def tracks_csv(eth: Path, n_frames: int = 40) -> pd.DataFrame:
    """A user's tracks file: the first ``n_frames`` frames of zara01, with a header."""
    df = read_eth(eth, f"all_data/{ZARA1}.txt")
    frames = np.sort(df["frame"].unique())[:n_frames]
    df = df[df["frame"].isin(frames)].copy()
    df["frame"] = df["frame"].astype(int)
    df["agent_id"] = df["agent_id"].astype(int)
    return df.reset_index(drop=True)


def ngsim_txt(path: Path, rows: int, scale: float = 1.0, seed: int = 0) -> Path:
    """A synthetic NGSIM period text file (18 columns, feet; ``scale`` multiplies the
    positions and sizes, e.g. 304.8 for millimetres)."""
    from cftraj.bench.ngsim_synthetic import synth_period, txt_frame

    df = synth_period(rows, 20.0, 7 * 60 + 50, np.random.default_rng(seed))
    for c in ("Local_X", "Local_Y", "Global_X", "Global_Y", "v_length", "v_Width"):
        df[c] = np.round(df[c] * scale, 3)
    path.parent.mkdir(parents=True, exist_ok=True)
    txt_frame(df).to_csv(path, sep=" ", header=False, index=False)
    return path


def _opened(prefix: Path) -> Callable[[subprocess.Popen, float], bool]:
    """Ready once the process holds a file under ``prefix`` open (it is reading)."""
    prefix_s = str(prefix.resolve())

    def ready(proc: subprocess.Popen, t0: float) -> bool:
        try:
            for fd in os.listdir(f"/proc/{proc.pid}/fd"):
                try:
                    if os.readlink(f"/proc/{proc.pid}/fd/{fd}").startswith(prefix_s):
                        return True
                except OSError:
                    continue
        except OSError:
            return False
        return False

    return ready


def _exists(path: Path, then: float = 0.0) -> Callable[[subprocess.Popen, float], bool]:
    """Ready ``then`` seconds after ``path`` appeared."""
    seen: list[float] = []

    def ready(proc: subprocess.Popen, t0: float) -> bool:
        if not seen and path.exists():
            seen.append(time.perf_counter())
        return bool(seen) and time.perf_counter() - seen[0] >= then

    return ready


def _after(seconds: float) -> Callable[[subprocess.Popen, float], bool]:
    return lambda proc, t0: time.perf_counter() - t0 >= seconds


def _and_then(
    first: Callable[[subprocess.Popen, float], bool], seconds: float
) -> Callable[[subprocess.Popen, float], bool]:
    seen: list[float] = []

    def ready(proc: subprocess.Popen, t0: float) -> bool:
        if not seen and first(proc, t0):
            seen.append(time.perf_counter())
        return bool(seen) and time.perf_counter() - seen[0] >= seconds

    return ready


# -- aftermath checks ---------------------------------------------------------------------


def unchanged(path: Path, content: bytes, kind: str = "file") -> Callable[[Result], tuple | None]:
    def check(res: Result) -> tuple[str, str] | None:
        st = path.lstat() if path.is_symlink() or path.exists() else None
        if st is None:
            return "data lost", f"{path.name} is gone"
        if kind == "fifo" and not stat.S_ISFIFO(st.st_mode):
            return "data lost", "the FIFO was replaced"
        if kind == "symlink" and not stat.S_ISLNK(st.st_mode):
            return "data lost", "the symbolic link was replaced"
        if kind == "chardev" and not stat.S_ISCHR(st.st_mode):
            return "data lost", f"{path} is no longer a character device"
        if kind in ("file", "symlink") and path.read_bytes() != content:
            return "data lost", f"{path.name} was overwritten"
        return None

    return check


def no_results_before_error(res: Result) -> tuple[str, str] | None:
    if res.rc == 2 and ("ADE" in res.stdout or "ade" in res.stdout):
        return "late error", "the evaluation ran before the --out error"
    return None


def same_n(reference: Path, out: Path) -> Callable[[Result], tuple | None]:
    def check(res: Result) -> tuple[str, str] | None:
        if res.rc != 0:
            return None
        want = json.loads(reference.read_text())[0]["n_trajectories"]
        got = json.loads(out.read_text())[0]["n_trajectories"]
        if got != want:
            return "silent bad output", f"n = {got}, the UTF-8 file gives {want}"
        return "ok", f"n = {got} as the UTF-8 file"

    return check


def finite_predictions(out: Path, n_agents: int | None = None) -> Callable[[Result], tuple | None]:
    def check(res: Result) -> tuple[str, str] | None:
        if res.rc != 0:
            return None
        if not out.is_file():
            return "silent bad output", "exit 0 without the output file"
        table = pd.read_csv(out)
        if not np.isfinite(table[["x", "y"]].to_numpy(dtype=float)).all():
            return "silent bad output", "empty or non-finite x, y"
        return None

    return check


def file_created(out: Path) -> Callable[[Result], tuple | None]:
    def check(res: Result) -> tuple[str, str] | None:
        if res.rc == 0 and not out.is_file():
            return "silent bad output", f"exit 0 but no {out.name}"
        if res.rc == 0:
            return "ok", f"{out.parent.name}/ created"
        return None

    return check


def first_line_is_error(res: Result) -> tuple[str, str] | None:
    err = _lines(res.stderr)
    if res.rc == 2 and err and not err[0].startswith("cftraj: "):
        return "unclear message", f"first stderr line: {err[0][:60]}"
    return None


def all_of(*checks: Callable[[Result], tuple | None]) -> Callable[[Result], tuple | None]:
    def check(res: Result) -> tuple[str, str] | None:
        for c in checks:
            v = c(res)
            if v is not None:
                return v
        return None

    return check


# -- set-up ------------------------------------------------------------------------------------


def setup(work: Path, eth: Path, timeout: float, mem: int) -> dict[str, Path]:
    """The trained model, its broken variants and the reference evaluation."""
    paths: dict[str, Path] = {}
    runs = work / "runs"
    base = runs / "base"
    train = [
        "train",
        "v-lstm",
        "--dataset",
        "ethucy",
        "--data-dir",
        str(eth),
        "--split",
        "zara1",
        "--max-steps",
        "2",
        "--set",
        "train.batch_size=8",
    ]
    paths["train_argv"] = train  # type: ignore[assignment]
    if not (base / "model.safetensors").is_file():
        t0 = time.perf_counter()
        res = run_cli([*train, "--out", str(base)], timeout=600, mem_bytes=mem)
        if res.rc != 0:
            raise SystemExit(f"training the tiny model failed:\n{res.stderr[-3000:]}")
        print(f"set-up: trained {base} in {time.perf_counter() - t0:.0f} s", flush=True)
    paths["base"] = base
    # NaN weights: one tensor of the trained model set to NaN.
    nan = runs / "nan"
    if not nan.exists():
        shutil.copytree(base, nan)
        code = (
            "import sys, torch; from safetensors.torch import load_file, save_file\n"
            "p = sys.argv[1]; s = load_file(p)\n"
            "k = sorted(k for k, v in s.items() if v.is_floating_point())[0]\n"
            "s[k] = torch.full_like(s[k], float('nan')); save_file(s, p)\n"
        )
        subprocess.run([sys.executable, "-c", code, str(nan / "model.safetensors")], check=True)
    paths["nan"] = nan
    meta = json.loads((base / "model.json").read_text())
    variants: dict[str, bytes] = {
        "list": json.dumps([meta]).encode(),
        "null-context": json.dumps({**meta, "context": None}).encode(),
        "string-config": json.dumps({**meta, "config": "hidden_dim: 64"}).encode(),
        "negative-dt": json.dumps({**meta, "context": {**meta["context"], "dt": -0.4}}).encode(),
        "zero-history": json.dumps({**meta, "context": {**meta["context"], "n_hist": 0}}).encode(),
        "oversized-config": json.dumps(
            {**meta, "config": {**meta["config"], "hidden_dim": 1_000_000}}
        ).encode(),
        "latin-1": json.dumps({**meta, "dataset_note": "donn\u00e9es"}, ensure_ascii=False).encode(
            "latin-1"
        ),
    }
    for name, data in variants.items():
        folder = runs / f"json-{name}"
        if not folder.exists():
            shutil.copytree(base, folder)
        (folder / "model.json").write_bytes(data)
        paths[f"json-{name}"] = folder
    # Unfinished copies of the base run: a crafted pickle as last.ckpt; a resume.
    for name in ("pickle", "resume"):
        folder = runs / name
        if not folder.exists():
            shutil.copytree(base, folder)
            (folder / "model.safetensors").unlink()
        paths[name] = folder
    marker = work / "pwned"
    code = (
        "import pickle, sys, pathlib\n"
        "class P:\n"
        "    def __reduce__(self):\n"
        "        return (pathlib.Path.touch, (pathlib.Path(sys.argv[2]),))\n"
        "pickle.dump({'state_dict': P()}, open(sys.argv[1], 'wb'))\n"
    )
    subprocess.run(
        [
            sys.executable,
            "-c",
            code,
            str(paths["pickle"] / "checkpoints" / "last.ckpt"),
            str(marker),
        ],
        check=True,
    )
    paths["marker"] = marker
    # The reference evaluation of the clean zara1 file.
    clean = write_eth_dir(work, "eth-clean", eth, {}, keep=(f"all_data/{ZARA1}.txt",))
    ref = work / "ref-zara1.json"
    if not ref.is_file():
        res = run_cli(
            [
                "evaluate",
                "--model",
                "cv",
                "--dataset",
                "ethucy",
                "--data-dir",
                str(clean),
                "--split",
                "zara1",
                "--out",
                str(ref),
            ],
            timeout=timeout,
            mem_bytes=mem,
        )
        if res.rc != 0:
            raise SystemExit(f"the reference evaluation failed:\n{res.stderr[-3000:]}")
    paths["ref"] = ref
    return paths


def device_refusal_in_place() -> tuple[bool, str]:
    """Whether ``cftraj.io.check_output_file`` refuses /dev/null (without writing)."""
    code = (
        "import sys\n"
        "from cftraj.errors import CftrajError\n"
        "try:\n"
        "    from cftraj.io import check_output_file\n"
        "except ImportError:\n"
        "    sys.exit(3)\n"
        "try:\n"
        "    check_output_file('/dev/null')\n"
        "except CftrajError:\n"
        "    sys.exit(0)\n"
        "sys.exit(4)\n"
    )
    rc = subprocess.run([sys.executable, "-c", code], capture_output=True).returncode
    if rc == 0:
        return True, ""
    why = {3: "no cftraj.io.check_output_file", 4: "check_output_file accepts /dev/null"}
    return False, why.get(rc, f"probe failed (exit {rc})")


# -- the cases ---------------------------------------------------------------------------------


def build_cases(work: Path, eth: Path, p: dict, only: set[str] | None) -> list[Case]:  # noqa: PLR0915
    base, nan = str(p["base"]), str(p["nan"])
    cases: list[Case] = []
    zara_rel = f"all_data/{ZARA1}.txt"
    zara = read_eth(eth, zara_rel)
    inp = work / "inputs"
    inp.mkdir(exist_ok=True)

    def predict(tracks: Path, out: Path | str, ckpt: str = base, dt: str = "0.4") -> list[str]:
        return [
            "predict",
            "--checkpoint",
            ckpt,
            "--input",
            str(tracks),
            "--dt",
            dt,
            "--out",
            str(out),
        ]

    def evaluate(data: Path, *extra: str, ckpt: str | None = None) -> list[str]:
        model = ["--checkpoint", ckpt] if ckpt else ["--model", "cv"]
        return [
            "evaluate",
            *model,
            "--dataset",
            "ethucy",
            "--data-dir",
            str(data),
            "--split",
            "zara1",
            *extra,
        ]

    tracks = tracks_csv(eth)
    good = inp / "tracks.csv"
    tracks.to_csv(good, index=False)
    out = work / "out"
    out.mkdir(exist_ok=True)

    # 1. One off-grid frame id.
    t = tracks.copy()
    t.loc[len(t) // 2, "frame"] += 3
    t.to_csv(f := inp / "offgrid.csv", index=False)
    cases.append(
        Case(
            "1",
            "predict: one off-grid frame id",
            predict(f, out / "1a.csv"),
            pattern=r"line \d+.*frame",
        )
    )
    d = write_eth_dir(work, "eth-offgrid", eth, {zara_rel: eth_text(stray_frame(zara)).encode()})
    cases.append(
        Case(
            "1", "evaluate ETH/UCY: one off-grid frame id", evaluate(d), pattern=r"line \d+.*frame"
        )
    )
    rel = "train/crowds_zara02_train.txt"
    d = write_eth_dir(
        work,
        "eth-offgrid-train",
        eth,
        {rel: eth_text(stray_frame(read_eth(eth, rel))).encode()},
        keep=("*",),
    )
    train = [a if a != str(eth) else str(d) for a in p["train_argv"]]
    cases.append(
        Case(
            "1",
            "train ETH/UCY: one off-grid frame id in a training file",
            [*train, "--out", str(work / "runs" / "offgrid")],
            pattern=r"line \d+.*frame",
        )
    )

    # 2. NaN weights.
    cases.append(
        Case(
            "2",
            "predict: NaN weights",
            predict(good, out / "2a.csv", ckpt=nan),
            pattern=r"NaN",
            check=finite_predictions(out / "2a.csv"),
        )
    )
    cases.append(Case("2", "evaluate: NaN weights", evaluate(eth, ckpt=nan), pattern=r"NaN"))

    # 3. A single agent: no window.
    one = zara[zara["agent_id"] == zara["agent_id"].iloc[0]]
    d = write_eth_dir(work, "eth-one-agent", eth, {zara_rel: eth_text(one).encode()})
    cases.append(
        Case(
            "3", "evaluate ETH/UCY: a file with a single agent", evaluate(d), pattern=r"no .*window"
        )
    )

    # 4. Millimetres.
    mm = zara.copy()
    mm[["x", "y"]] *= 1000
    d = write_eth_dir(work, "eth-mm", eth, {zara_rel: eth_text(mm).encode()})
    cases.append(
        Case(
            "4",
            "evaluate ETH/UCY: coordinates in millimetres",
            evaluate(d),
            expect="warn",
            pattern=r"m/s",
        )
    )
    t = tracks.copy()
    t[["x", "y"]] *= 1000
    t.to_csv(f := inp / "mm.csv", index=False)
    cases.append(
        Case(
            "4",
            "predict: coordinates in millimetres",
            predict(f, out / "4b.csv"),
            expect="warn",
            pattern=r"m/s",
        )
    )

    # 5. Data lost.
    fifo = out / "out.fifo"
    fifo.unlink(missing_ok=True)  # a run of the unfixed code may have replaced it
    os.mkfifo(fifo)
    cases.append(
        Case(
            "5",
            "predict --out a FIFO",
            predict(good, fifo),
            pattern=r"FIFO|not a regular file",
            check=unchanged(fifo, b"", "fifo"),
        )
    )
    target = out / "precious.csv"
    target.write_bytes(b"keep me\n")
    link = out / "link.csv"
    link.unlink(missing_ok=True)
    link.symlink_to(target)
    cases.append(
        Case(
            "5",
            "predict --out a symbolic link",
            predict(good, link),
            pattern=r"symbolic link",
            check=unchanged(link, b"keep me\n", "symlink"),
        )
    )
    dev = Path("/dev/null")
    in_place, why = device_refusal_in_place()
    cases.append(
        Case(
            "5",
            "predict --out /dev/null",
            predict(good, dev),
            pattern=r"device|not a regular file",
            check=unchanged(dev, b"", "chardev"),
            skip=None if in_place else ("data lost", f"not run: {why}"),
        )
    )
    same = inp / "same.csv"
    same.write_bytes(good.read_bytes())
    cases.append(
        Case(
            "5",
            "predict --out equal to --input",
            predict(same, same),
            pattern=r"input",
            check=unchanged(same, good.read_bytes()),
        )
    )
    same2 = inp / "same2.csv"
    same2.write_bytes(good.read_bytes())
    cases.append(
        Case(
            "5",
            "predict --out the input by another path",
            predict(inp / ".." / "inputs" / "same2.csv", same2),
            pattern=r"input",
            check=unchanged(same2, good.read_bytes()),
        )
    )
    ev_fifo = out / "eval.fifo"
    ev_fifo.unlink(missing_ok=True)
    os.mkfifo(ev_fifo)
    cases.append(
        Case(
            "5",
            "evaluate --out a FIFO",
            evaluate(eth, "--out", str(ev_fifo)),
            pattern=r"FIFO|not a regular file",
            check=all_of(unchanged(ev_fifo, b"", "fifo"), no_results_before_error),
        )
    )

    # 6. Output paths.
    folder = out / "a-folder"
    folder.mkdir(exist_ok=True)
    cases.append(Case("6", "predict --out a folder", predict(good, folder), pattern=r"folder"))
    cases.append(
        Case(
            "6",
            "predict --out under /proc",
            predict(good, "/proc/cftraj-pred.csv"),
            pattern=r"/proc",
        )
    )
    cases.append(
        Case(
            "6",
            "evaluate --out a folder",
            evaluate(eth, "--out", str(folder)),
            pattern=r"folder",
            check=no_results_before_error,
        )
    )
    cases.append(
        Case(
            "6",
            "evaluate --out under /proc",
            evaluate(eth, "--out", "/proc/cftraj-eval.json"),
            pattern=r"/proc",
            check=no_results_before_error,
        )
    )
    afile = out / "a-file.txt"
    afile.write_bytes(b"not a folder\n")
    ng = ngsim_txt(inp / "us-101" / "trajectories-0750am-0805am.txt", 20_000)
    eth_bench = ["benchmark", "--dataset", "ethucy", "--data-dir", str(eth), "--models", "cv"]
    for command, argv in (
        ("train", p["train_argv"]),
        ("prepare ngsim", ["prepare", "ngsim", "--input", str(ng)]),
        ("simulate", ["simulate", "--clips", "4", "--workers", "1"]),
        ("benchmark", eth_bench),
    ):
        cases.append(
            Case(
                "6",
                f"{command} --out an existing file",
                [*argv, "--out", str(afile)],
                pattern=r"not a folder",
                check=unchanged(afile, b"not a folder\n"),
            )
        )
    new = out / "new-folder" / "deeper" / "p.csv"
    shutil.rmtree(out / "new-folder", ignore_errors=True)
    cases.append(
        Case(
            "6",
            "predict --out in a missing folder",
            predict(good, new),
            expect="ok",
            check=file_created(new),
        )
    )
    cases.append(
        Case(
            "6",
            "evaluate --out under a file",
            evaluate(eth, "--out", str(afile / "r.json")),
            pattern=r"a-file\.txt",
            check=no_results_before_error,
        )
    )

    # 7. Encodings.
    text = (eth / zara_rel).read_text()
    for enc, name in (("utf-16", "UTF-16 (BOM)"), ("utf-16-le", "UTF-16-LE, no BOM")):
        d = write_eth_dir(work, f"eth-{enc}", eth, {zara_rel: text.encode(enc)})
        o = out / f"7-{enc}.json"
        cases.append(
            Case(
                "7",
                f"evaluate ETH/UCY: {name} file",
                evaluate(d, "--out", str(o)),
                expect="ok",
                check=same_n(p["ref"], o),
            )
        )
    d = write_eth_dir(
        work, "eth-latin1", eth, {zara_rel: ("# donn\u00e9es zara01\n" + text).encode("latin-1")}
    )
    cases.append(
        Case(
            "7", "evaluate ETH/UCY: latin-1 file (a comment line)", evaluate(d), pattern=r"line 1\b"
        )
    )
    good_text = good.read_text()
    (f := inp / "utf16.csv").write_bytes(good_text.encode("utf-16"))
    cases.append(
        Case(
            "7",
            "predict: UTF-16 tracks",
            predict(f, out / "7c.csv"),
            expect="ok",
            check=finite_predictions(out / "7c.csv"),
        )
    )
    t = tracks.copy()
    t["remarqu\u00e9"] = "\u00e9t\u00e9"
    (f := inp / "latin1.csv").write_bytes(t.to_csv(index=False).encode("latin-1"))
    cases.append(
        Case(
            "7",
            "predict: latin-1 tracks (an extra column)",
            predict(f, out / "7d.csv"),
            expect="ok",
            check=finite_predictions(out / "7d.csv"),
        )
    )
    ng16 = inp / "utf16" / "us-101" / "trajectories-0750am-0805am.txt"
    ng16.parent.mkdir(parents=True, exist_ok=True)
    ng16.write_bytes(ng.read_text().encode("utf-16"))
    cases.append(
        Case(
            "7",
            "prepare ngsim: UTF-16 text file",
            ["prepare", "ngsim", "--input", str(ng16), "--out", str(out / "7e")],
            pattern=r"UTF-16",
        )
    )

    # 8. Duplicate columns after case folding.
    t = tracks.copy()
    t["X"] = t["x"]
    t.to_csv(f := inp / "dupcol.csv", index=False)
    cases.append(
        Case(
            "8", "predict: columns x and X", predict(f, out / "8.csv"), pattern=r"'x'.*'X'|'X'.*'x'"
        )
    )

    # 9. Time steps.
    for dt in ("1e-300", "1e300", "nan", "inf", "-0.4"):
        cases.append(
            Case("9", f"predict --dt {dt}", predict(good, out / "9.csv", dt=dt), pattern=r"--dt|dt")
        )

    # 10. model.json.
    for name in (
        "list",
        "null-context",
        "string-config",
        "negative-dt",
        "zero-history",
        "oversized-config",
        "latin-1",
    ):
        cases.append(
            Case(
                "10",
                f"predict: model.json {name}",
                predict(good, out / "10.csv", ckpt=str(p[f"json-{name}"])),
                pattern=r"model\.json",
            )
        )

    # 11. A stray frame id of 1e8 in a 121-row CSV.
    t = tracks.head(121).copy()
    t.loc[len(t) - 1, "frame"] = 100_000_000
    t.to_csv(f := inp / "stray1e8.csv", index=False)
    cases.append(
        Case(
            "11",
            "predict: frame id 1e8 in a 121-row CSV",
            predict(f, out / "11.csv"),
            pattern=r"line \d+",
            timeout=60,
        )
    )

    # 12. Ctrl-C.
    runs = work / "runs"
    shutil.rmtree(runs / "int", ignore_errors=True)
    cases.append(
        Case(
            "12",
            "Ctrl-C during train",
            [*[a if a != "2" else "400" for a in p["train_argv"]], "--out", str(runs / "int")],
            expect="interrupt",
            ready=_exists(runs / "int" / "logs", 1.5),
        )
    )
    shutil.rmtree(out / "sim-int", ignore_errors=True)
    cases.append(
        Case(
            "12",
            "Ctrl-C during simulate (2 workers)",
            ["simulate", "--out", str(out / "sim-int"), "--clips", "40", "--workers", "2"],
            expect="interrupt",
            ready=_exists(out / "sim-int" / "runs", 4.0),
        )
    )
    big = ngsim_txt(inp / "big" / "us-101" / "trajectories-0750am-0805am.txt", 600_000)
    shutil.rmtree(out / "prep-int", ignore_errors=True)
    cases.append(
        Case(
            "12",
            "Ctrl-C during prepare ngsim",
            ["prepare", "ngsim", "--input", str(big), "--out", str(out / "prep-int")],
            expect="interrupt",
            ready=_and_then(_opened(big), 0.5),
        )
    )
    cases.append(
        Case(
            "12",
            "Ctrl-C during evaluate",
            [
                "evaluate",
                "--checkpoint",
                base,
                "--dataset",
                "ethucy",
                "--data-dir",
                str(eth),
                "--split",
                "all",
            ],
            expect="interrupt",
            # Its files are read in a blink (the open files are seldom seen): a few
            # seconds in, it is evaluating.
            ready=_after(4.0),
        )
    )
    cases.append(
        Case(
            "12",
            "Ctrl-C during predict's start-up",
            predict(good, out / "12.csv"),
            expect="interrupt",
            ready=_after(1.0),
        )
    )
    shutil.rmtree(out / "bench-int", ignore_errors=True)
    cases.append(
        Case(
            "12",
            "Ctrl-C during benchmark",
            [
                "benchmark",
                "--dataset",
                "ethucy",
                "--data-dir",
                str(eth),
                "--out",
                str(out / "bench-int"),
                "--models",
                "v-lstm",
                "--splits",
                "zara1",
                "--ablations",
                "none",
                "--max-steps",
                "400",
            ],
            expect="interrupt",
            ready=_exists(out / "bench-int" / "runs", 8.0),
        )
    )

    # 13. Misleading messages.
    cases.append(
        Case(
            "13",
            "predict --input a folder",
            predict(inp, out / "13.csv"),
            pattern=r"folder|directory",
        )
    )
    three = "".join(f"{f}\t{a}\t{x}\n" for f, a, x, _ in zara.head(200).itertuples(index=False))
    d = write_eth_dir(work, "eth-3col", eth, {zara_rel: three.encode()})
    cases.append(Case("13", "evaluate ETH/UCY: a 3-column file", evaluate(d), pattern=r"3 columns"))
    five = "".join(
        f"{f}\t{a}\t{x}\t{y}\t0.0\n" for f, a, x, y in zara.head(200).itertuples(index=False)
    )
    d = write_eth_dir(work, "eth-5col", eth, {zara_rel: five.encode()})
    cases.append(Case("13", "evaluate ETH/UCY: a 5-column file", evaluate(d), pattern=r"5 columns"))
    t = tracks.copy()
    t["length"], t["width"] = 0.5, 0.5
    t.loc[3, "length"] = -1.0
    t.to_csv(f := inp / "neglength.csv", index=False)
    cases.append(
        Case(
            "13",
            "predict: a negative length",
            predict(f, out / "13d.csv"),
            pattern=r"line 5, column 'length'.*-1",
        )
    )
    ngmm = ngsim_txt(inp / "mm" / "us-101" / "trajectories-0750am-0805am.txt", 20_000, 304.8)
    cases.append(
        Case(
            "13",
            "prepare ngsim: millimetres",
            ["prepare", "ngsim", "--input", str(ngmm), "--out", str(out / "13e")],
            pattern=r"feet|unit|millimet",
        )
    )
    t = tracks.drop(columns=["y"])
    (f := inp / "utf16-noy.csv").write_bytes(t.to_csv(index=False).encode("utf-16"))
    cases.append(
        Case(
            "13",
            "predict: UTF-16 tracks without y",
            predict(f, out / "13f.csv"),
            pattern=r"missing required column 'y'",
        )
    )
    cases.append(
        Case(
            "13",
            "train: resume from a crafted pickle",
            [*p["train_argv"], "--out", str(p["pickle"])],
            pattern=r"refusing to load",
            check=all_of(
                first_line_is_error,
                lambda r: ("data lost", "the pickle ran") if p["marker"].exists() else None,
            ),
        )
    )

    # 14. Resume through another spelling of the same data folder.
    rel_eth = os.path.relpath(eth, work)
    resume = [a if a != str(eth) else rel_eth for a in p["train_argv"]]
    cases.append(
        Case(
            "14",
            "train: resume with a relative --data-dir",
            [*resume, "--out", str(p["resume"])],
            expect="ok",
            cwd=work,
            check=file_created(p["resume"] / "model.safetensors"),
        )
    )

    cases += round_three_cases(work, eth, p, inp, out, tracks)
    if only:
        cases = [c for c in cases if c.cls in only]
    return cases


def _session_left(sid: int, tmp: Path) -> Callable[[Result], tuple | None]:
    """After the command's process alone was killed: no process of its session alive
    10 s later, and no temporary SUMO folder in ``tmp``."""

    def members() -> list[int]:
        found = []
        for stat_file in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat_file.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[3]) == sid[0] and fields[0] != "Z":
                found.append(int(stat_file.parent.name))
        return found

    def check(res: Result) -> tuple[str, str] | None:
        end = time.monotonic() + 10
        while members() and time.monotonic() < end:
            time.sleep(0.2)
        alive, left = members(), list(tmp.glob("cftraj-sumo-*"))
        for pid in alive:
            os.kill(pid, signal.SIGKILL)
        if alive or left:
            return "orphans", f"{len(alive)} processes alive after 10 s, {len(left)} temp folders"
        return "ok", "no process, no temporary folder after 10 s"

    return check


def round_three_cases(
    work: Path, eth: Path, p: dict, inp: Path, out: Path, tracks: pd.DataFrame
) -> list[Case]:
    """The classes of "Bad input, round three" (15 to 20)."""
    base = p["base"]
    cases: list[Case] = []
    data = work / "eth-copy"
    if not data.exists():
        shutil.copytree(eth, data)
    zara = data / "all_data" / f"{ZARA1}.txt"
    train_file = sorted((data / "train").glob("*.txt"))[0]
    ev = ["evaluate", "--model", "cv", "--dataset", "ethucy", "--split", "zara1"]
    ev += ["--data-dir", str(data)]

    # 15. Outputs inside what the command reads, under any spelling.
    link = work / "zara-hardlink.txt"
    if not link.exists():
        os.link(zara, link)
    weights, csv = base / "model.safetensors", base / "logs" / "version_0" / "metrics.csv"
    good = inp / "tracks.csv"
    for name, argv, victim in (
        ("evaluate --out the test file it reads", [*ev, "--out", str(zara)], zara),
        ("evaluate --out a train file", [*ev, "--out", str(train_file)], train_file),
        ("evaluate --out a hard link of the test file", [*ev, "--out", str(link)], zara),
        ("evaluate --out data/../data/all_data/x.json",
         [*ev, "--out", str(data / ".." / data.name / "all_data" / "x.json")], zara),
        ("predict --out the run's weights",
         ["predict", "--checkpoint", str(base), "--input", str(good), "--dt", "0.4",
          "--out", str(weights)], weights),
        ("evaluate --checkpoint --out the run's weights",
         ["evaluate", "--checkpoint", str(base), "--dataset", "ethucy", "--split", "zara1",
          "--data-dir", str(data), "--out", str(weights)], weights),
        ("plot curves --out the run's metrics.csv",
         ["plot", "curves", str(base), "--out", str(csv)], csv),
        ("plot curves --out the run's weights",
         ["plot", "curves", str(base), "--out", str(weights)], weights),
    ):  # fmt: skip
        content = victim.read_bytes()
        cases.append(
            Case(
                "15", name, argv, pattern=r"input (file|folder)", check=unchanged(victim, content)
            )  # fmt: skip
        )

    # 16. A finished run of another model in the --out folder.
    train = [a if a != "v-lstm" else "cs-lstm" for a in p["train_argv"]]
    cases.append(
        Case(
            "16",
            "train cs-lstm --out a finished v-lstm run",
            [*train, "--out", str(base)],
            pattern=r"holds a different run \(v-lstm",
            check=unchanged(weights, weights.read_bytes()),
        )  # fmt: skip
    )

    # 17. Large or odd requests that ended in tracebacks.
    big = inp / "big-scene.csv"
    if not big.exists():
        n, t = 100_000, 31
        f = np.repeat(np.arange(t), n)
        a = np.tile(np.arange(n), t)
        x = np.tile((np.arange(n) // 200) * 10.0, t) + f * 1.5
        y = np.tile((np.arange(n) % 200) * 3.6, t)
        pd.DataFrame({"frame": f, "agent_id": a, "x": x, "y": y}).to_csv(big, index=False)
    cases += [
        Case("17", "predict 100,000 agents, v-lstm (its rows in parts)",
             ["predict", "--checkpoint", str(base), "--input", str(big), "--dt", "0.4",
              "--out", str(out / "17a.csv")], expect="ok",
             check=finite_predictions(out / "17a.csv", 100_000)),
        Case("17", "predict 100,000 agents, packaged cs-lstm (pools: refused)",
             ["predict", "--model", "cs-lstm", "--pretrained", "--input", str(big), "--dt",
              "0.1", "--out", str(out / "17b.csv")], pattern=r"100,000 agents"),
        Case("17", "evaluate --device cuda on a CPU build", [*ev, "--device", "cuda"],
             pattern=r"no CUDA device|cuda"),
        Case("17", "evaluate --device foo", [*ev, "--device", "foo"],
             pattern=r"not a torch device"),
        Case("17", "train --accelerator gpu without a GPU",
             [*p["train_argv"], "--out", str(out / "17e"), "--accelerator", "gpu"],
             pattern=r"accelerator gpu",
             check=lambda r: ("silent bad output", "left a run folder")
             if (out / "17e").exists() else None),
        Case("17", "simulate --seed -1", ["simulate", "--out", str(out / "17f"), "--seed", "-1"],
             pattern=r"--seed"),
        Case("17", "--threads 100000", ["--threads", "100000", "stats", str(out)],
             pattern=r"--threads"),
        Case("17", "evaluate cv-sampled --samples 100000000",
             ["evaluate", "--model", "cv-sampled", "--dataset", "ethucy", "--split", "zara1",
              "--data-dir", str(data), "--samples", "100000000"], pattern=r"--samples"),
    ]  # fmt: skip
    syn = work / "syn-list"
    syn.mkdir(exist_ok=True)
    (syn / "manifest.json").write_text("[1, 2, 3]\n")
    broken = work / "runs" / "binary-log"
    if not broken.exists():
        shutil.copytree(base, broken)
    (broken / "logs" / "version_0" / "metrics.csv").write_bytes(b"\x00\xff\xfe\x00 not csv")
    cases += [
        Case("17", "evaluate a manifest.json that is a JSON list",
             ["evaluate", "--model", "cv", "--dataset", "synthetic", "--data-dir", str(syn)],
             pattern=r"manifest"),
        Case("17", "plot curves with a binary metrics.csv",
             ["plot", "curves", str(broken), "--out", str(out / "17k.png")],
             pattern=r"metrics\.csv"),
    ]  # fmt: skip

    # 18. Planning cost independent of the request.
    cases.append(
        Case(
            "18",
            "simulate --clips 1000000000",
            ["simulate", "--out", str(out / "18a"), "--clips", "1000000000"],
            pattern=r"--clips",
            timeout=20,
        )  # fmt: skip
    )

    # 19. The parent alone killed: its workers go with it.
    for sig in (signal.SIGKILL, signal.SIGTERM):
        tmp = work / f"tmp-19-{sig.name}"
        tmp.mkdir(exist_ok=True)
        sid = [0]

        def ready(proc: subprocess.Popen, t0: float, tmp: Path = tmp, sid: list = sid) -> bool:
            sid[0] = proc.pid  # started in a session of its own: its id is its pid
            return len(list(tmp.glob("cftraj-sumo-*"))) >= 2

        cases.append(
            Case(
                "19",
                f"simulate, {sig.name} to the parent alone",
                [
                    "simulate",
                    "--out",
                    str(out / f"19-{sig.name}"),
                    "--clips",
                    "400",
                    "--scenarios",
                    "highway",
                    "--workers",
                    "2",
                ],
                expect="killed",
                ready=ready,
                kill_parent=sig,
                env={"TMPDIR": str(tmp)},
                check=_session_left(sid, tmp),
                timeout=90,
            )  # fmt: skip
        )

    # 20. The smaller things a user meets.
    sep = inp / "semicolon.csv"
    tracks.to_csv(sep, index=False, sep=";")
    nolane = inp / "ngsim-nolane.csv"
    cols = ["Vehicle_ID", "Frame_ID", "Global_Time", "Local_X", "Local_Y", "v_Length"]
    cols += ["v_Width", "v_Class", "Location"]
    pd.DataFrame([[1, 1, 0, 0.0, 0.0, 15.0, 6.0, 2, "us-101"]], columns=cols).to_csv(
        nolane, index=False
    )
    one = out / "20c.json"
    cases += [
        Case("20", "predict --model cv on a CSV",
             ["predict", "--model", "cv", "--input", str(good), "--dt", "0.4", "--out",
              str(out / "20a.csv")], expect="ok", check=finite_predictions(out / "20a.csv")),
        Case("20", "predict --model cv --pretrained on a CSV",
             ["predict", "--model", "cv", "--pretrained", "--input", str(good), "--dt", "0.4",
              "--out", str(out / "20b.csv")], expect="ok",
             check=finite_predictions(out / "20b.csv")),
        Case("20", "evaluate one split --out: a list", [*ev, "--out", str(one)], expect="ok",
             check=lambda r: None if r.rc or isinstance(json.loads(one.read_text()), list)
             else ("silent bad output", "not a list")),
        Case("20", "--threads after the command", [*ev, "--threads", "2"], expect="ok"),
        Case("20", "predict: a semicolon-separated CSV",
             ["predict", "--model", "cv", "--input", str(sep), "--dt", "0.4", "--out",
              str(out / "20e.csv")], pattern=r"semicolon"),
        Case("20", "prepare ngsim: a CSV export without Lane_ID",
             ["prepare", "ngsim", "--input", str(nolane), "--out", str(out / "20f")],
             pattern=r"Lane_ID(?!.*Frame_ID\?)"),
    ]  # fmt: skip
    return cases


# -- main ----------------------------------------------------------------------------------------


def first_line(res: Result | None) -> str:
    if res is None:
        return ""
    err = _lines(res.stderr)
    return err[0] if err else ""


def print_table(rows: list[Row]) -> None:
    header = ("class", "case", "exit", "first stderr line", "verdict")
    body = []
    for r in rows:
        rc = "" if r.result is None else str(r.result.rc)
        line = first_line(r.result).replace("\x00", "\\0")
        line = line if len(line) <= 96 else line[:93] + "..."
        verdict = r.verdict + (f" ({r.note})" if r.note and r.verdict != "ok" else "")
        body.append((r.case.cls, r.case.name, rc, line, verdict))
    widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(header)]
    widths[3] = min(widths[3], 96)
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    print(fmt.format(*header))
    print(fmt.format(*("-" * w for w in widths)))
    for b in body:
        print(fmt.format(*b))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workdir", type=Path, default=Path("/tmp/cftraj-bad"))
    ap.add_argument("--ethucy", type=Path, default=ROOT.parent / "shared" / "data" / "ethucy")
    ap.add_argument("--only", default=None, help="comma-separated classes, e.g. 1,5,12")
    ap.add_argument("--timeout", type=float, default=180.0, help="seconds per command")
    ap.add_argument("--mem-gb", type=float, default=4.0, help="address-space limit per command")
    ap.add_argument("--keep", action="store_true", help="reuse the work folder's set-up")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows as JSON")
    args = ap.parse_args()
    eth = args.ethucy.resolve()
    if not (eth / "all_data").is_dir():
        raise SystemExit(f"{eth}: no ETH/UCY copy (give --ethucy)")
    work = args.workdir.resolve()
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True, exist_ok=True)
    mem = int(args.mem_gb * 2**30)
    t0 = time.perf_counter()
    paths = setup(work, eth, args.timeout, mem)
    only = None if args.only is None else {c.strip() for c in args.only.split(",")}
    cases = build_cases(work, eth, paths, only)
    print(f"set-up {time.perf_counter() - t0:.0f} s; {len(cases)} cases", flush=True)
    rows: list[Row] = []
    for i, case in enumerate(cases, 1):
        if case.skip is not None:
            rows.append(Row(case, *case.skip))
        else:
            res = run_cli(
                case.argv,
                timeout=case.timeout or args.timeout,
                mem_bytes=mem,
                cwd=case.cwd,
                ready=case.ready,
                kill_parent=case.kill_parent,
                extra_env=case.env,
            )
            rows.append(Row(case, *judge(case, res), result=res))
        r = rows[-1]
        print(
            f"[{i}/{len(cases)}] {case.cls} {case.name}: {r.verdict}"
            + (f" ({r.note})" if r.note else "")
            + ("" if r.result is None else f", {r.result.seconds:.1f} s"),
            flush=True,
        )
    print()
    print_table(rows)
    counts = Counter(r.verdict for r in rows)
    classes = sorted({c.cls for c in cases}, key=int)
    print(
        f"\ncases {len(rows)} over {len(classes)} classes: "
        + ", ".join(f"{v} {counts.get(v, 0)}" for v in VERDICTS if counts.get(v) or v == "ok")
        + f"; {time.perf_counter() - t0:.0f} s"
    )
    if args.json is not None:
        args.json.write_text(
            json.dumps(
                [
                    {
                        "class": r.case.cls,
                        "case": r.case.name,
                        "exit": None if r.result is None else r.result.rc,
                        "stderr": None if r.result is None else r.result.stderr[-4000:],
                        "first_line": first_line(r.result),
                        "verdict": r.verdict,
                        "note": r.note,
                    }
                    for r in rows
                ],
                indent=2,
            )
            + "\n"
        )
    return 0 if counts.get("ok", 0) == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
