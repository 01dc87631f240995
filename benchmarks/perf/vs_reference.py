"""cftraj's CS-LSTM against the reference implementation, side by side on the same data.

    python benchmarks/perf/vs_reference.py --reference CHECKOUT [--workdir /tmp/vsref]
        [--rows 6e5] [--batches 40] [--rounds 3] [--threads 2]

``CHECKOUT`` is a checkout of the public reference code (nachiket92/conv-social-pooling:
``model.py`` and ``utils.py``); this script never contains it.  It copies the two files
into the work folder with their ``.cuda()`` calls removed and their ``.byte()`` masks
made ``.bool()`` (what current PyTorch on a CPU needs), and changes nothing else.

The data is synthetic NGSIM of the real format (``benchmarks/perf/ngsim_prepare.py``),
prepared once by ``cftraj prepare ngsim --write-mat 5``: the reference reads the
``TrainSet.mat``/``TestSet.mat`` it writes, cftraj the prepared folder with the same
windows.  Both sides run CS-LSTM at the reference's size with its maneuver decoder, at
batch 128, one process each with ``--threads`` torch threads and no loader workers:

* training: the reference's NLL phase (``maskedNLL`` + the maneuvers' cross-entropy,
  gradient clipping at 10, Adam) over its ``DataLoader``; cftraj's ``LitModel`` in a
  Lightning ``Trainer`` over its data module (``train_rows: ego``, the reference's
  loss rows), as ``cftraj train`` runs it;
* evaluation: the reference's forward pass in test mode (it decodes all six maneuver
  combinations) and ``maskedMSETest`` over its loader; cftraj's ``predict`` (the
  predicted maneuver only) and the same squared-error sums over batches of windows.

cftraj's side sets the allocator as ``cftraj train`` does (freed memory kept for reuse,
:func:`cftraj.runtime.keep_freed_memory`).  The reference runs as published, and with
``--reference-allocator both`` (the default) also with that same setting, so that the
ratio shows what the setting gives and what the code does.

Each measurement is a fresh subprocess, timed after ``--warmup`` batches; the rounds
interleave them, and the best of the rounds is reported with the ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

_REF_CHILD = r"""
import sys, time, json, torch
sys.path.insert(0, sys.argv[1])
torch.set_num_threads(int(sys.argv[4]))
if sys.argv[7] == "kept":
    from cftraj.runtime import keep_freed_memory
    assert keep_freed_memory()
from torch.utils.data import DataLoader
from model import highwayNet
from utils import ngsimDataset, maskedNLL, maskedMSETest
mode, mat, batches, warmup = sys.argv[2], sys.argv[3], int(sys.argv[5]), int(sys.argv[6])
args = {"use_cuda": False, "encoder_size": 64, "decoder_size": 128, "in_length": 16,
        "out_length": 25, "grid_size": (13, 3), "soc_conv_depth": 64, "conv_3x1_depth": 16,
        "dyn_embedding_size": 32, "input_embedding_size": 32, "num_lat_classes": 3,
        "num_lon_classes": 2, "use_maneuvers": True, "train_flag": mode == "train"}
torch.manual_seed(0)
net = highwayNet(args)
ds = ngsimDataset(mat)
loader = DataLoader(ds, batch_size=128, shuffle=True, num_workers=0, collate_fn=ds.collate_fn)
opt = torch.optim.Adam(net.parameters())
bce = torch.nn.BCELoss()
samples, t0 = 0, None
for i, (hist, nbrs, mask, lat, lon, fut, op_mask) in enumerate(loader):
    if i == warmup:
        t0, samples = time.perf_counter(), 0
    if i == warmup + batches:
        break
    if mode == "train":
        fut_pred, lat_pred, lon_pred = net(hist, nbrs, mask, lat, lon)
        loss = maskedNLL(fut_pred, fut, op_mask) + bce(lat_pred, lat) + bce(lon_pred, lon)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 10)
        opt.step()
    else:
        with torch.no_grad():
            fut_pred, lat_pred, lon_pred = net(hist, nbrs, mask, lat, lon)
            best = torch.zeros_like(fut_pred[0])
            for k in range(lat_pred.shape[0]):
                idx = torch.argmax(lon_pred[k]) * 3 + torch.argmax(lat_pred[k])
                best[:, k, :] = fut_pred[idx][:, k, :]
            maskedMSETest(best, fut, op_mask)
    samples += hist.shape[1]
print(json.dumps({"samples_per_s": samples / (time.perf_counter() - t0), "batches": i - warmup}))
"""

_OURS_CHILD = r"""
import sys, time, json, logging, warnings
import numpy as np, torch
torch.set_num_threads(int(sys.argv[3]))
from cftraj.runtime import keep_freed_memory
keep_freed_memory()  # as cftraj train and the other commands do
import lightning.pytorch as pl
from cftraj.data.batch import collate_windows
from cftraj.data.registry import get_dataset
from cftraj.models import build_model
from cftraj.models.learned import ModelContext
from cftraj.train.module import LitModel, WindowDataModule
from cftraj.train.config import default_config
mode, data, batches, warmup = sys.argv[1], sys.argv[2], int(sys.argv[4]), int(sys.argv[5])
logging.getLogger("lightning.pytorch").setLevel(logging.ERROR)
warnings.filterwarnings("ignore")
info = get_dataset("ngsim")
cfg = {**default_config("cs-lstm")["model"], "use_maneuvers": True, "train_rows": "ego"}
part = "train" if mode == "train" else "test"
ws = info.load(data, "all-locations", part)
ctx = ModelContext.of(info, ws)
torch.manual_seed(0)
model = build_model("cs-lstm", cfg, ctx)
if mode == "train":
    class Clock(pl.Callback):
        def on_train_batch_start(self, trainer, module, batch, i):
            if i == warmup:
                self.t0, self.samples = time.perf_counter(), 0
        def on_train_batch_end(self, trainer, module, out, batch, i):
            if i >= warmup:
                self.samples += batch.num_windows
    clock = Clock()
    dm = WindowDataModule(info, data, "all-locations", batch_size=128)
    trainer = pl.Trainer(max_steps=warmup + batches, limit_val_batches=0, logger=False,
                         enable_checkpointing=False, enable_progress_bar=False,
                         enable_model_summary=False, gradient_clip_val=10.0,
                         callbacks=[clock], num_sanity_val_steps=0)
    trainer.fit(LitModel(model, lr=1e-3), datamodule=dm)
    rate = clock.samples / (time.perf_counter() - clock.t0)
else:
    model.eval()
    order = np.random.default_rng(0).permutation(ws.num_windows)
    sq = torch.zeros(ws.spec.n_fut)
    n = torch.zeros(ws.spec.n_fut)
    samples, t0 = 0, None
    for i in range(warmup + batches):
        if i == warmup:
            t0, samples = time.perf_counter(), 0
        batch = collate_windows(ws, order[i * 128 % ws.num_windows:][:128])
        pred = model.predict(batch)
        ego = batch.window_ptr[:-1]
        ok = batch.fut_valid[ego]
        err = (pred.mean[ego] - batch.fut[ego]).square().sum(-1)
        sq += torch.where(ok, err, 0.0).sum(0)
        n += ok.sum(0)
        samples += batch.num_windows
    rate = samples / (time.perf_counter() - t0)
print(json.dumps({"samples_per_s": rate}))
"""


def prepare(workdir: Path, reference: Path, rows: float) -> tuple[Path, Path]:
    """The patched reference copy and the prepared data (made once per work folder)."""
    ref = workdir / "reference"
    ref.mkdir(parents=True, exist_ok=True)
    for name in ("model.py", "utils.py"):
        text = (reference / name).read_text()
        text = text.replace(".cuda()", "").replace(".byte()", ".bool()")
        (ref / name).write_text(text)
    data = workdir / "prepared"
    if not (data / "TrainSet.mat").is_file():
        from cftraj.bench.ngsim_synthetic import write_synthetic

        csv = write_synthetic(workdir / "raw", int(rows), "csv", 20.0, 0)[0]
        subprocess.run(
            [
                sys.executable,
                "-m",
                "cftraj",
                "prepare",
                "ngsim",
                "--input",
                str(csv),
                "--out",
                str(data),
                "--write-mat",
                "5",
            ],
            check=True,
        )
    return ref, data


def measure(cmd: list[str], threads: int) -> float:
    env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[:4])}...: failed\n{out.stderr[-3000:]}")
    return float(json.loads(out.stdout.strip().splitlines()[-1])["samples_per_s"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", required=True, type=Path, help="checkout of the reference")
    ap.add_argument("--workdir", type=Path, default=Path("/tmp/vsref"))
    ap.add_argument("--rows", type=float, default=6e5, help="rows of synthetic NGSIM")
    ap.add_argument("--batches", type=int, default=40)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reference-allocator", choices=("both", "default", "kept"), default="both",
                    help="the reference as published (default), with cftraj's allocator "
                         "setting (kept), or both")  # fmt: skip
    args = ap.parse_args()
    for name in ("model.py", "utils.py"):
        if not (args.reference / name).is_file():
            raise SystemExit(f"{args.reference}: no {name} (a checkout of the reference?)")
    ref, data = prepare(args.workdir, args.reference, args.rows)
    n, w, t = str(args.batches), str(args.warmup), str(args.threads)
    allocators = ("default", "kept") if args.reference_allocator == "both" else (
        args.reference_allocator,)  # fmt: skip
    runs: dict[tuple[str, str], list[str]] = {}
    for mode, mat in (("train", "TrainSet.mat"), ("eval", "TestSet.mat")):
        for alloc in allocators:
            name = "reference" if alloc == "default" else "ref+alloc"
            runs[(name, mode)] = [sys.executable, "-c", _REF_CHILD, str(ref), mode,
                                  str(data / mat), t, n, w, alloc]  # fmt: skip
        runs[("cftraj", mode)] = [sys.executable, "-c", _OURS_CHILD, mode, str(data), t, n, w]
    best: dict[tuple[str, str], float] = {}
    for r in range(args.rounds):
        for key, cmd in runs.items():
            t0 = time.perf_counter()
            rate = measure(cmd, args.threads)
            best[key] = max(best.get(key, 0.0), rate)
            print(f"round {r + 1}: {key[0]:<9} {key[1]:<5} {rate:8.0f} samples/s "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)  # fmt: skip
    from cftraj.bench.timing import cpu_model

    cpu = cpu_model("unknown CPU")
    print(f"\nbest of {args.rounds} rounds, {args.threads} threads, batch 128, {cpu}")
    refs = [name for name in ("reference", "ref+alloc") if (name, "train") in best]
    print(f"{'':<6}" + "".join(f"{name:>11}" for name in refs) + f"{'cftraj':>9}"
          + "".join(f"{'/ ' + name:>13}" for name in refs))  # fmt: skip
    for mode in ("train", "eval"):
        ours = best[("cftraj", mode)]
        rates = [best[(name, mode)] for name in refs]
        print(f"{mode:<6}" + "".join(f"{a:>11.0f}" for a in rates) + f"{ours:>9.0f}"
              + "".join(f"{ours / a:>12.2f}x" for a in rates))  # fmt: skip
    print(
        f"\nreproduce: python benchmarks/perf/vs_reference.py --reference CHECKOUT "
        f"--rounds {args.rounds} --threads {args.threads} --batches {args.batches}"
    )


if __name__ == "__main__":
    main()
