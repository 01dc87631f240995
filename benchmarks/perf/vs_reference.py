"""cftraj's CS-LSTM against the reference implementation, side by side on the same data.

    python benchmarks/perf/vs_reference.py --reference CHECKOUT [--workdir /tmp/vsref]
        [--rows 6e5] [--batches 40] [--rounds 3] [--threads 2] [--table-out FILE.json]
    python benchmarks/perf/vs_reference.py --reference CHECKOUT --time-to-accuracy
        [--ref-epochs 5,3] [--ref-patience N] [--set KEY=VALUE] [--tta-dir DIR]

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

``--time-to-accuracy`` measures a trained model instead of a step.  Both sides train
at once (``--threads`` each; on a 2-core machine one core each, the same load for
both) on the same windows, each by its own recipe:

* the reference as its ``train.py`` trains it: ``--ref-epochs`` (5 of MSE pre-training,
  then 3 of NLL + maneuver cross-entropy), validated at each epoch's end, and the
  epoch of the best validation RMSE at 5 s kept (its own validation pass, an MSE or an
  NLL, replaced by that RMSE: the same one forward pass over the validation set).  Its
  8 epochs were chosen for all of NGSIM; on a smaller dataset ``--ref-epochs 5,200
  --ref-patience 5`` trains its NLL phase until 5 epochs bring no better validation;
* cftraj as a user's first ``cftraj train cs-lstm --dataset ngsim`` does, with the
  packaged defaults and their stopping rule (``--set KEY=VALUE`` adds settings,
  ``--max-steps`` caps the budget for a quick check).

Printed for each: the wall time to its end and to its kept checkpoint (the reference's
best epoch's end; for cftraj the kept ``model.safetensors``' validation, read from its
checkpoint's time stamp), its steps, and its kept model's test RMSE at 5 s, computed
the same way for both (the reference's ``evaluate.py``: its predicted maneuver's mean,
each window's ego, the squared errors pooled over windows), in metres; constant
velocity's on the same rows beside them.  The result goes to ``result.json`` in
``--tta-dir`` (``WORKDIR/time-to-accuracy``), with the reference's validation curve; a
later call with that file there prints it (and writes ``--table-out``) without
training again.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

# The reference's network at its published size (its train.py's arguments), put
# before each reference child's code.
_REFERENCE_ARGS = """
REFERENCE_ARGS = {"use_cuda": False, "encoder_size": 64, "decoder_size": 128, "in_length": 16,
                  "out_length": 25, "grid_size": (13, 3), "soc_conv_depth": 64,
                  "conv_3x1_depth": 16, "dyn_embedding_size": 32, "input_embedding_size": 32,
                  "num_lat_classes": 3, "num_lon_classes": 2, "use_maneuvers": True}
"""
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
args = {**REFERENCE_ARGS, "train_flag": mode == "train"}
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


# The reference trained as its train.py trains it, validated by RMSE at 5 s each epoch.
_REF_TTA_CHILD = r"""
import copy, json, sys, time, torch
sys.path.insert(0, sys.argv[1])
torch.set_num_threads(int(sys.argv[3]))
from torch.utils.data import DataLoader
from model import highwayNet
from utils import ngsimDataset, maskedMSE, maskedNLL, maskedMSETest
data, pre, post, patience = sys.argv[2], int(sys.argv[4]), int(sys.argv[5]), int(sys.argv[6])
args = {**REFERENCE_ARGS, "train_flag": True}
torch.manual_seed(0)
t0 = time.perf_counter()
net = highwayNet(args)
opt = torch.optim.Adam(net.parameters())
bce = torch.nn.BCELoss()
def loader(name, shuffle):
    ds = ngsimDataset(data + "/" + name)
    return DataLoader(ds, batch_size=128, shuffle=shuffle, num_workers=0, collate_fn=ds.collate_fn)
train, val = loader("TrainSet.mat", True), loader("ValSet.mat", True)
@torch.no_grad()
def rmse5(batches):
    net.train_flag = False
    sq = n = 0.0
    for hist, nbrs, mask, lat, lon, fut, op_mask in batches:
        fut_pred, lat_pred, lon_pred = net(hist, nbrs, mask, lat, lon)
        pick = lon_pred.argmax(1) * 3 + lat_pred.argmax(1)
        best = torch.stack(fut_pred)[pick, :, torch.arange(pick.numel())].transpose(0, 1)
        l, c = maskedMSETest(best, fut, op_mask)
        sq, n = sq + float(l[-1]), n + float(c[-1])
    net.train_flag = True
    return (sq / n) ** 0.5 * 0.3048  # feet to metres, as its evaluate.py
curve, kept, best = [], None, float("inf")
for epoch in range(pre + post):
    for hist, nbrs, mask, lat, lon, fut, op_mask in train:
        fut_pred, lat_pred, lon_pred = net(hist, nbrs, mask, lat, lon)
        if epoch < pre:
            loss = maskedMSE(fut_pred, fut, op_mask)
        else:
            loss = maskedNLL(fut_pred, fut, op_mask) + bce(lat_pred, lat) + bce(lon_pred, lon)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 10)
        opt.step()
    v = rmse5(val)
    curve.append({"epoch": epoch + 1, "wall_s": time.perf_counter() - t0, "val_rmse5": v})
    print(json.dumps(curve[-1]), file=sys.stderr, flush=True)
    if v < best:
        best, kept, at, best_epoch = v, copy.deepcopy(net.state_dict()), curve[-1]["wall_s"], epoch
    elif patience and epoch >= pre and epoch - max(best_epoch, pre - 1) >= patience:
        break
wall = time.perf_counter() - t0
net.load_state_dict(kept)
test = rmse5(loader("TestSet.mat", False))
print(json.dumps({"wall_s": wall, "wall_to_kept_s": at, "val_rmse5": best,
                  "test_rmse5": test, "steps": len(curve) * len(train), "curve": curve}))
"""

# cftraj's kept model evaluated as the reference's evaluate.py does (ego rows, pooled).
_OURS_TEST_CHILD = r"""
import json, sys, numpy as np, torch
from cftraj.data.batch import collate_windows
from cftraj.data.registry import get_dataset
from cftraj.models import load_predictor
torch.set_num_threads(int(sys.argv[3]))
if sys.argv[1] == "cv":
    from cftraj.models import get_predictor
    model = get_predictor("cv")
else:
    model = load_predictor(sys.argv[1])
ws = get_dataset("ngsim").load(sys.argv[2], "all-locations", "test")
sq = n = 0.0
with torch.no_grad():
    for start in range(0, ws.num_windows, 512):
        batch = collate_windows(ws, np.arange(start, min(start + 512, ws.num_windows)))
        ego = batch.window_ptr[:-1]
        pred = model.predict(batch).mean[ego, -1]
        ok = batch.fut_valid[ego, -1]
        sq += float((pred - batch.fut[ego, -1]).square().sum(-1)[ok].sum())
        n += float(ok.sum())
print(json.dumps({"test_rmse5": (sq / n) ** 0.5}))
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


def _last_json(text: str) -> dict:
    """The JSON object a child printed on its last line."""
    return json.loads(text.strip().splitlines()[-1])


def _test_rmse5(model: str, data: Path, threads: int) -> float:
    """The test RMSE at 5 s of ``model`` (a run folder, or ``cv``) on the prepared data,
    as the reference's evaluate.py computes it (``_OURS_TEST_CHILD``)."""
    out = subprocess.run(
        [sys.executable, "-c", _OURS_TEST_CHILD, model, str(data), str(threads)],
        capture_output=True, text=True, check=True,
        env={**os.environ, "OMP_NUM_THREADS": str(threads)},
    )  # fmt: skip
    return float(_last_json(out.stdout)["test_rmse5"])


def measure(cmd: list[str], threads: int) -> float:
    env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[:4])}...: failed\n{out.stderr[-3000:]}")
    return float(_last_json(out.stdout)["samples_per_s"])


def train_to_models(args: argparse.Namespace, ref: Path, data: Path, out: Path) -> dict:
    """Both sides trained at once, each by its own recipe (the module docstring), their
    kept models tested; what ``out/result.json`` holds."""
    from cftraj.bench.timing import cpu_model
    from cftraj.bench.training import run_train

    ours_run = out / "cftraj"
    if ours_run.exists():
        raise SystemExit(f"{ours_run}: a run without its result.json; remove it first")
    out.mkdir(parents=True, exist_ok=True)
    pre, post = args.ref_epochs
    env = {**os.environ, "OMP_NUM_THREADS": str(args.threads)}
    t0, started = time.perf_counter(), time.time()
    reference = subprocess.Popen(
        [sys.executable, "-c", _REFERENCE_ARGS + _REF_TTA_CHILD, str(ref), str(data),
         str(args.threads), str(pre), str(post), str(args.ref_patience or 0)],
        stdout=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    argv = ["cs-lstm", "--dataset", "ngsim", "--data-dir", str(data), "--split",
            "all-locations", "--out", str(ours_run),
            *(a for kv in args.set for a in ("--set", kv))]  # fmt: skip
    if args.max_steps is not None:
        argv += ["--max-steps", str(args.max_steps)]
    ours = run_train(argv, args.threads)
    ours_wall = None
    while ours_wall is None or reference.poll() is None:
        time.sleep(1.0)
        if ours_wall is None and ours.poll() is not None:
            if ours.returncode != 0:
                reference.kill()
                raise SystemExit(f"cftraj train failed (rc {ours.returncode})")
            ours_wall = time.perf_counter() - t0
    stdout = reference.communicate()[0]
    if reference.returncode != 0:
        raise SystemExit(f"the reference's training failed (rc {reference.returncode})")
    info = json.loads((ours_run / "run.json").read_text())
    # The kept weights are those of the best validation: its checkpoint's time stamp.
    best_ckpt = ours_run / "checkpoints" / "best.ckpt"
    result = {
        "cpu": cpu_model("unknown CPU"),
        "threads": args.threads,
        "ref_epochs": [pre, post],
        "ref_patience": args.ref_patience,
        "set": args.set,
        "max_steps": args.max_steps,
        "reference": _last_json(stdout),
        "cftraj": {
            "wall_s": ours_wall,
            "wall_to_kept_s": best_ckpt.stat().st_mtime - started
            if best_ckpt.is_file()
            else float("nan"),
            "test_rmse5": _test_rmse5(str(ours_run), data, args.threads),
            "steps": info["steps"],
            "run": info,
        },
    }
    (out / "result.json").write_text(json.dumps(result, indent=2))
    return result


def time_to_accuracy(args: argparse.Namespace, ref: Path, data: Path) -> None:
    """Train both (or read ``WORKDIR/time-to-accuracy/result.json``), print the table."""
    out = args.tta_dir or args.workdir / "time-to-accuracy"
    if (out / "result.json").is_file():
        print(f"reusing {out / 'result.json'} (remove {out} to train again)")
        result = json.loads((out / "result.json").read_text())
    else:
        result = train_to_models(args, ref, data, out)
    if "cv" not in result:  # constant velocity on the same test rows
        result["cv"] = {"test_rmse5": _test_rmse5("cv", data, args.threads)}
        (out / "result.json").write_text(json.dumps(result, indent=2))
    theirs, mine = result["reference"], result["cftraj"]
    print(f"\ntime to a trained model, {result['threads']} thread(s) each, at once, "
          f"{result['cpu']}")  # fmt: skip
    print(f"{'':<10}{'steps':>8}{'wall (s)':>10}{'to kept (s)':>12}{'test RMSE 5 s (m)':>19}")
    for name, r in (("reference", theirs), ("cftraj", mine)):
        print(f"{name:<10}{r['steps']:>8,}{r['wall_s']:>10,.0f}{r['wall_to_kept_s']:>12,.0f}"
              f"{r['test_rmse5']:>19.3f}")  # fmt: skip
    print(f"{'cv':<10}{'':>30}{result['cv']['test_rmse5']:>19.3f}")
    print(
        f"cftraj / reference: wall {mine['wall_s'] / theirs['wall_s']:.2f}x, test RMSE at 5 s "
        f"{mine['test_rmse5'] / theirs['test_rmse5']:.3f}x"
    )
    pre, post = result["ref_epochs"]
    sets = "".join(f" --set {kv}" for kv in result["set"])
    capped = f" --max-steps {result['max_steps']}" if result["max_steps"] else ""
    if result.get("ref_patience"):
        capped = f" --ref-patience {result['ref_patience']}" + capped
    command = (
        f"python benchmarks/perf/vs_reference.py --reference CHECKOUT --time-to-accuracy "
        f"--threads {result['threads']} --ref-epochs {pre},{post}{sets}{capped}"
    )
    print(f"\nreproduce: {command}")
    from cftraj.bench.tables import Table, write_table

    steps_per_epoch = theirs["steps"] // len(theirs["curve"])
    last = theirs["curve"][-1]["epoch"]
    shown = [c for c in theirs["curve"] if c["epoch"] % 5 == 0 or c["epoch"] in (1, last)]
    curve = Table(
        columns=("epoch", "phase", "steps", "wall (s)", "validation RMSE 5 s (m)"),
        align="rlrrr",
        rows=tuple(
            (
                str(c["epoch"]),
                "MSE" if c["epoch"] <= pre else "NLL",
                f"{c['epoch'] * steps_per_epoch:,}",
                f"{c['wall_s']:,.0f}",
                f"{c['val_rmse5']:.2f}",
            )
            for c in shown
        ),  # fmt: skip
        about=f"the reference's validation curve, {result['cpu']}",
        command=command,
    )
    print("\nthe reference's validation curve\n" + curve.markdown())
    if args.curve_out is not None:
        write_table(args.curve_out, curve)
    if args.table_out is not None:
        patience = f", patience {result['ref_patience']}" if result.get("ref_patience") else ""
        budget = f", {result['max_steps']:,} steps" if result["max_steps"] else ""
        rows = tuple(
            (name, f"{r['steps']:,}", f"{r['wall_s']:,.0f}", f"{r['wall_to_kept_s']:,.0f}",
             f"{r['wall_s'] / theirs['wall_s']:.2f}×", f"{r['test_rmse5']:.3f}",
             f"{r['test_rmse5'] / theirs['test_rmse5']:.3f}")
            for name, r in ((f"reference (its train.py, {pre}+{post} epochs{patience})", theirs),
                            (f"cftraj (packaged defaults{sets}{budget})", mine))
        ) + (("constant velocity", "", "", "", "", f"{result['cv']['test_rmse5']:.3f}",
              f"{result['cv']['test_rmse5'] / theirs['test_rmse5']:.3f}"),)  # fmt: skip
        write_table(args.table_out, Table(
            columns=("training", "steps", "wall (s)", "to the kept model (s)",
                     "wall ÷ reference's", "test RMSE 5 s (m)", "÷ reference's"),
            align="lrrrrrr",
            rows=rows,
            about=f"CS-LSTM trained to a model by each implementation's own recipe, both at "
                  f"once, {result['threads']} thread(s) each, {result['cpu']}",
            command=command,
        ))  # fmt: skip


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
    ap.add_argument(
        "--time-to-accuracy",
        action="store_true",
        help="train both to a model (the module docstring) instead of timing steps",
    )
    ap.add_argument(
        "--ref-epochs",
        default=(5, 3),
        type=lambda v: tuple(int(x) for x in v.split(",")),
        help="the reference's MSE and NLL epochs (its train.py: 5,3)",
    )
    ap.add_argument(
        "--ref-patience",
        type=int,
        default=None,
        help="stop the reference's NLL phase after this many epochs without a better "
        "validation RMSE (its train.py: none, the epochs above)",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a cftraj training setting beyond the packaged defaults",
    )
    ap.add_argument("--max-steps", type=int, default=None, help="cap cftraj's budget (a check)")
    ap.add_argument("--tta-dir", type=Path, default=None,
                    help="the time-to-accuracy runs (WORKDIR/time-to-accuracy)")  # fmt: skip
    ap.add_argument("--table-out", type=Path, default=None, help="the docs' table file to write")
    ap.add_argument("--curve-out", type=Path, default=None,
                    help="the reference's validation curve (--time-to-accuracy)")  # fmt: skip
    args = ap.parse_args()  # fmt: skip
    for name in ("model.py", "utils.py"):
        if not (args.reference / name).is_file():
            raise SystemExit(f"{args.reference}: no {name} (a checkout of the reference?)")
    ref, data = prepare(args.workdir, args.reference, args.rows)
    if args.time_to_accuracy:
        time_to_accuracy(args, ref, data)
        return
    n, w, t = str(args.batches), str(args.warmup), str(args.threads)
    allocators = ("default", "kept") if args.reference_allocator == "both" else (
        args.reference_allocator,)  # fmt: skip
    runs: dict[tuple[str, str], list[str]] = {}
    for mode, mat in (("train", "TrainSet.mat"), ("eval", "TestSet.mat")):
        for alloc in allocators:
            name = "reference" if alloc == "default" else "ref+alloc"
            runs[(name, mode)] = [sys.executable, "-c", _REFERENCE_ARGS + _REF_CHILD, str(ref),
                                  mode, str(data / mat), t, n, w, alloc]  # fmt: skip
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
    rows = []
    for mode in ("train", "eval"):
        ours = best[("cftraj", mode)]
        rates = [best[(name, mode)] for name in refs]
        print(f"{mode:<6}" + "".join(f"{a:>11.0f}" for a in rates) + f"{ours:>9.0f}"
              + "".join(f"{ours / a:>12.2f}x" for a in rates))  # fmt: skip
        label = "training, samples/s" if mode == "train" else "evaluation, samples/s"
        rows.append((label, *(f"{a:,.0f}" for a in rates), f"{ours:,.0f}",
                     *(f"{ours / a:.2f}×" for a in rates)))  # fmt: skip
    command = (
        f"python benchmarks/perf/vs_reference.py --reference CHECKOUT "
        f"--rounds {args.rounds} --threads {args.threads} --batches {args.batches}"
    )
    print(f"\nreproduce: {command}")
    if args.table_out is not None:
        from cftraj.bench.tables import Table, write_table

        names = {"reference": "reference", "ref+alloc": "reference, allocator set"}
        write_table(args.table_out, Table(
            columns=("", *(names[n] for n in refs), "cftraj",
                     *(f"cftraj ÷ {names[n]}" for n in refs)),
            align="l" + "r" * (2 * len(refs) + 1),
            rows=tuple(rows),
            about=f"CS-LSTM side by side, best of {args.rounds} interleaved rounds, "
                  f"{args.threads} thread(s) each, batch 128, {cpu}",
            command=command,
        ))  # fmt: skip


if __name__ == "__main__":
    main()
