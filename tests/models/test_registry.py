"""Loading a run folder: model.json is checked like a training config, weights by shape
and value, and NaN/inf are refused where predictions leave the model."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from cftraj.data.batch import collate_windows
from cftraj.data.registry import DatasetInfo
from cftraj.errors import CftrajError
from cftraj.models import load_predictor
from cftraj.models.learned import META_FILE, WEIGHTS_FILE


def _variants(meta: dict) -> dict[str, bytes]:
    ctx, cfg = meta["context"], meta["config"]
    win = ctx["window"]
    # The context as files written before it carried its WindowSpec held it.
    old = {k: v for k, v in ctx.items() if k != "window"} | {
        "n_hist": win["n_hist"],
        "n_fut": win["n_fut"],
        "dt": win["dt"],
    }
    return {
        "a list": json.dumps([meta]).encode(),
        "a null context": json.dumps({**meta, "context": None}).encode(),
        "a string config": json.dumps({**meta, "config": "hidden_dim: 64"}).encode(),
        "a negative dt": json.dumps(
            {**meta, "context": {**ctx, "window": {**win, "dt": -0.4}}}
        ).encode(),
        "a zero history": json.dumps(
            {**meta, "context": {**ctx, "window": {**win, "n_hist": 0}}}
        ).encode(),
        "a huge dt": json.dumps(
            {**meta, "context": {**ctx, "window": {**win, "dt": 1e308}}}
        ).encode(),
        "an old negative dt": json.dumps({**meta, "context": {**old, "dt": -0.4}}).encode(),
        "an old zero history": json.dumps({**meta, "context": {**old, "n_hist": 0}}).encode(),
        "an old unknown key": json.dumps({**meta, "context": {**old, "n_fut_": 3}}).encode(),
        "a zero pos_scale": json.dumps({**meta, "config": {**cfg, "pos_scale": 0}}).encode(),
        "an oversized config": json.dumps(
            {**meta, "config": {**cfg, "hidden_dim": 10**6}}
        ).encode(),
        "latin-1 text": json.dumps({**meta, "note": "donn\u00e9es"}, ensure_ascii=False).encode(
            "latin-1"
        ),
        "an unknown model": json.dumps({**meta, "model": "v-lstmm"}).encode(),
        "an unknown key": json.dumps({**meta, "config": {**cfg, "hiden_dim": 8}}).encode(),
        "a grid that is a list": json.dumps({**meta, "context": {**ctx, "grid": [1]}}).encode(),
    }


MESSAGES = {
    "a list": r"expected a JSON object, got list",
    "a null context": r"context: expected a mapping of settings, got None",
    "a string config": r"config: expected a mapping of settings, got 'hidden_dim: 64'",
    "a negative dt": r"context\.window\.dt: must be a positive number of seconds from 0\.0001 "
    r"to 3600",
    "a huge dt": r"context\.window\.dt: must be a positive number of seconds from .*, got 1e\+308",
    "an old negative dt": r"context\.window\.dt: must be a positive number of seconds from 0\.0001",
    "an old zero history": r"context\.window\.n_hist: must be 1 to 10000 steps, got 0",
    "an old unknown key": r"context: unknown key 'n_fut_'",
    "a zero pos_scale": r"config\.pos_scale: must be positive metres, got 0\.0",
    "a zero history": r"context\.window\.n_hist: must be 1 to 10000 steps, got 0",
    "an oversized config": r"weights do not fit the 'v-lstm' model model\.json describes",
    "latin-1 text": r"not UTF-8 text \(byte \d+: invalid continuation byte\)",
    "an unknown model": r"unknown model 'v-lstmm'",
    "an unknown key": r"config: unknown key 'hiden_dim'; did you mean 'hidden_dim'",
    "a grid that is a list": r"context\.grid: expected a mapping",
}


@pytest.mark.parametrize("variant", list(MESSAGES))
def test_malformed_model_json_is_refused_naming_it(
    vlstm_run: Path, tmp_path: Path, variant: str
) -> None:
    import shutil

    run = tmp_path / "broken"
    shutil.copytree(vlstm_run, run)
    meta = json.loads((run / META_FILE).read_text())
    (run / META_FILE).write_bytes(_variants(meta)[variant])
    with pytest.raises(
        CftrajError, match=r"broken/model\.(json|safetensors).*" + MESSAGES[variant]
    ):
        load_predictor(run)


def test_nan_weights_are_refused_by_name(vlstm_run: Path) -> None:
    from safetensors.torch import load_file, save_file

    state = load_file(str(vlstm_run / WEIGHTS_FILE))
    key = sorted(k for k, v in state.items() if v.is_floating_point())[0]
    state[key] = torch.full_like(state[key], float("nan"))
    save_file(state, str(vlstm_run / WEIGHTS_FILE))
    with pytest.raises(CftrajError, match=rf"weight '{key}' holds NaN or inf"):
        load_predictor(vlstm_run)


def test_nan_predictions_are_refused_naming_the_window(
    vlstm_run: Path, tmp_path: Path, toy_dataset: DatasetInfo
) -> None:
    model = load_predictor(vlstm_run)
    batch = collate_windows(toy_dataset.load(tmp_path, "main", "test"), [5, 6])
    assert torch.isfinite(model.predict(batch).mean).all()
    with torch.no_grad():
        next(model.parameters()).fill_(float("inf"))
    with pytest.raises(
        CftrajError,
        match=r"model 'v-lstm' predicted NaN or inf for window 5 \(row 0 of the batch, "
        r"agent slot 0\) in its mean",
    ):
        model.predict(batch)


def test_a_context_saved_before_it_carried_its_objects_maps_to_them() -> None:
    from cftraj.config import from_dict, to_dict
    from cftraj.data.grid import GridSpec
    from cftraj.data.registry import CollisionGeometry
    from cftraj.data.windows import WindowSpec
    from cftraj.models.learned import ModelContext, context_fields

    old = {"n_hist": 8, "n_fut": 12, "dt": 0.4, "dataset": "toy", "grid": {}, "pos_scale": 1.0}
    assert from_dict(ModelContext, context_fields({**old, "collision": {}})) == ModelContext(
        WindowSpec(dt=0.4, n_hist=8, n_fut=12), "toy"
    )
    grid = {"kind": "metric", "n_lon": 9, "n_lat": 9, "cell_size": 0.8}
    saved = {**old, "grid": grid, "collision": {"kind": "box", "radius": 0.1}, "pos_scale": 10}
    new = ModelContext(
        WindowSpec(dt=0.4, n_hist=8, n_fut=12),
        "toy",
        GridSpec.metric(9, 9, 0.8),
        10.0,
        CollisionGeometry("box"),
    )
    assert from_dict(ModelContext, context_fields(saved)) == new
    # Today's files hold the objects, and read back as they were written.
    written = to_dict(new)
    assert written["window"] == {"dt": 0.4, "n_hist": 8, "n_fut": 12, "stride_sec": None,
                                 "min_focal": 1}  # fmt: skip
    assert from_dict(ModelContext, context_fields(written)) == new
