"""Fault injection: ``kill -9`` the long commands at random moments, resume, compare.

    python benchmarks/qa/faults.py --workdir /tmp/cftraj-faults [--trials 3] [--kills 2]
        [--jobs simulate,prepare,train,benchmark] [--seed 0]

For each job it first runs the command once without interruption (the reference) and
times it.  Then, ``--trials`` times, it starts the same command in a fresh folder and
kills its whole process group with SIGKILL at a random moment (uniform over 5-95 % of
the reference's wall time), ``--kills`` times in a row, each time restarting the same
command in the same folder, and finally lets it finish.  The finished output is
compared with the reference:

* ``simulate``: every file of the dataset (run shards, labels, manifest) byte for byte;
* ``prepare``: the prepared windows (``*.npz``, ``tracks/*.parquet``) byte for byte and
  ``report.json`` without its timings;
* ``train``: the exported weights (``model.safetensors``) byte for byte;
* ``benchmark``: every entry of ``results.json`` without its timings.

A kill can leave a temporary file (``.NAME.pidPID.*.tmp``) that was being written; it
is never taken for a result (results appear only by an atomic rename), the command's
next run in that folder deletes it, and the script counts any still there at the end.
A kill that lands after the command had already finished is not counted as a kill.
The summary line (runs, kills, resumes, mismatches) is what the README quotes; the
exit status is 1 on any mismatch.

The jobs are small (a 120-clip dataset, a synthetic NGSIM file of 600,000 rows, short
trainings) so the whole script takes several minutes on two cores.  Kills that land
while the command is still importing test little; the summary says how many restarts
found finished units or a checkpoint to resume from.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

CLI = [sys.executable, "-m", "cftraj", "--threads", "1"]
#: Result fields that legitimately differ between runs (wall-clock timings).
VOLATILE = {"seconds", "seconds_total", "wall_s", "timings_sec"}


@dataclass
class Job:
    name: str
    argv: list[str]  # "{out}" is replaced by the output folder
    compare: str  # files | prepare | weights | results
    state: str  # glob of the finished units / checkpoints a restart resumes from


@dataclass
class Tally:
    runs: int = 0
    kills: int = 0
    resumes: int = 0
    from_state: int = 0
    mismatches: int = 0
    leftovers: int = 0
    notes: list[str] = field(default_factory=list)


def _start(argv: list[str], log: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    with log.open("ab") as fh:
        return subprocess.Popen(
            argv, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True, env=env
        )


def _run(argv: list[str], log: Path) -> float:
    t0 = time.perf_counter()
    proc = _start(argv, log)
    if proc.wait() != 0:
        raise SystemExit(f"command failed ({proc.returncode}): {' '.join(argv)}; see {log}")
    return time.perf_counter() - t0


def _kill_after(argv: list[str], log: Path, delay: float) -> bool:
    """Start ``argv``, SIGKILL its process group after ``delay`` s; True if it was
    still running (a real kill)."""
    proc = _start(argv, log)
    try:
        proc.wait(timeout=delay)
        return False
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        return True


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _files(root: Path, patterns: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for pat in patterns:
        for p in sorted(root.glob(pat)):
            # Temporary files are not results (counted apart by _leftovers).
            if p.is_file() and not _is_temporary(p):
                out[str(p.relative_to(root))] = _sha(p)
    return out


def _strip(obj: object) -> object:
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in VOLATILE}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def _fingerprint(job: Job, out: Path) -> object:
    if job.compare == "files":
        return _files(out, ["manifest.json", "runs/*"])
    if job.compare == "prepare":
        report = _strip(json.loads((out / "report.json").read_text()))
        return {"files": _files(out, ["*.npz", "tracks/*.parquet"]), "report": report}
    if job.compare == "weights":
        return _files(out, ["model.safetensors", "model.json"])
    if job.compare == "results":
        return _strip(json.loads((out / "results.json").read_text()))
    raise ValueError(job.compare)


def _is_temporary(p: Path) -> bool:
    """The names :func:`cftraj.io.atomic_path` writes to before renaming."""
    return p.name.startswith(".") and p.name.endswith(".tmp")


def _leftovers(out: Path) -> list[str]:
    """Temporary files left by killed runs (never taken for results)."""
    return [str(p.relative_to(out)) for p in out.rglob("*") if _is_temporary(p)]


def run_job(job: Job, work: Path, trials: int, kills: int, rng: np.random.Generator) -> Tally:
    tally = Tally()
    ref = work / job.name / "reference"
    shutil.rmtree(ref, ignore_errors=True)
    log = work / job.name / "log.txt"
    log.parent.mkdir(parents=True, exist_ok=True)
    fmt = [a.format(out=ref) for a in job.argv]
    wall = _run(fmt, log)
    tally.runs += 1
    want = _fingerprint(job, ref)
    print(f"{job.name}: reference {wall:.1f} s", flush=True)
    for t in range(trials):
        out = work / job.name / f"trial-{t}"
        shutil.rmtree(out, ignore_errors=True)
        argv = [a.format(out=out) for a in job.argv]
        moments = []
        for _ in range(kills):
            delay = float(rng.uniform(0.05, 0.95)) * wall
            moments.append(f"{delay:.1f}s")
            if _kill_after(argv, log, delay):
                tally.kills += 1
                tally.resumes += 1
                # Did the killed run leave finished units for the restart to resume from?
                tally.from_state += any(p.is_file() for p in out.glob(job.state))
        _run(argv, log)
        tally.runs += 1
        ok = _fingerprint(job, out) == want
        left = _leftovers(out)
        tally.leftovers += len(left)
        if not ok:
            tally.mismatches += 1
            tally.notes.append(f"{job.name} trial {t}: output differs from the reference")
        state = "same as reference" if ok else "MISMATCH"
        if left:
            state += f" ({len(left)} temporary file(s) left by the kills)"
        print(f"{job.name}: trial {t} killed at {', '.join(moments)}: {state}", flush=True)
    return tally


def jobs(work: Path, names: list[str]) -> list[Job]:
    data = work / "simulate" / "reference"
    ngsim_raw = work / "prepare" / "raw"
    out: list[Job] = []
    sim = ["simulate", "--clips", "120", "--workers", "2", "--seed", "0", "--out", "{out}"]
    train = ["--dataset", "synthetic", "--data-dir", str(data)]
    for name in names:
        if name == "simulate":
            out.append(Job(name, [*CLI, *sim], "files", "runs/run-*.json"))
        elif name == "prepare":
            from cftraj.bench.ngsim_synthetic import write_synthetic

            shutil.rmtree(ngsim_raw, ignore_errors=True)
            inputs = write_synthetic(ngsim_raw, 600_000, "txt", 25.0, seed=0)
            argv = [*CLI, "prepare", "ngsim", "--input", *map(str, inputs), "--out", "{out}"]
            out.append(Job(name, argv, "prepare", "report.json"))
        elif name == "train":
            argv = [*CLI, "train", "v-lstm", *train, "--out", "{out}", "--max-epochs", "12"]
            argv += ["--set", "train.patience=12"]
            out.append(Job(name, argv, "weights", "checkpoints/last.ckpt"))
        elif name == "benchmark":
            argv = [*CLI, "benchmark", *train, "--out", "{out}", "--models", "cv,v-lstm,s-lstm"]
            argv += ["--ablations", "none", "--max-epochs", "3"]
            out.append(Job(name, argv, "results", "units/*.json"))
        else:
            raise SystemExit(f"unknown job {name!r}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--workdir", type=Path, default=Path("/tmp/cftraj-faults"))
    ap.add_argument("--jobs", default="simulate,prepare,train,benchmark")
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--kills", type=int, default=2, help="kills per trial before it finishes")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    names = args.jobs.split(",")
    if any(n in ("train", "benchmark") for n in names) and "simulate" not in names:
        data = args.workdir / "simulate" / "reference"
        if not (data / "manifest.json").is_file():
            raise SystemExit(f"train/benchmark need the simulate job's data in {data}")
    rng = np.random.default_rng(args.seed)
    total = Tally()
    t0 = time.perf_counter()
    for job in jobs(args.workdir, names):
        tally = run_job(job, args.workdir, args.trials, args.kills, rng)
        for k in ("runs", "kills", "resumes", "from_state", "mismatches", "leftovers"):
            setattr(total, k, getattr(total, k) + getattr(tally, k))
        total.notes += tally.notes
        print(
            f"{job.name}: runs {tally.runs}, kills {tally.kills}, resumes {tally.resumes} "
            f"({tally.from_state} from saved units/checkpoints), mismatches {tally.mismatches}",
            flush=True,
        )
    for note in total.notes:
        print(note)
    print(
        f"fault injection ({', '.join(names)}): runs {total.runs}, kills {total.kills}, "
        f"resumes {total.resumes} ({total.from_state} from saved units/checkpoints), "
        f"mismatches {total.mismatches}; temporary files left "
        f"{total.leftovers} ({(time.perf_counter() - t0) / 60:.1f} min)"
    )
    sys.exit(1 if total.mismatches else 0)


if __name__ == "__main__":
    main()
