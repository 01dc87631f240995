"""Learning curves read back from a run's logs, and drawn for several runs."""

from __future__ import annotations

from pathlib import Path

import pytest

from cftraj.data.registry import DatasetInfo
from cftraj.errors import CftrajError
from cftraj.train.logs import read_curves
from cftraj.train.run import train


def _run(tmp_path: Path, name: str) -> Path:
    cfg = {"batch_size": 16, "max_steps": 12, "val_every_steps": 4, "max_epochs": 50}
    return train(
        "v-lstm", "toy", tmp_path, tmp_path / name, overrides={"train": cfg}, progress=False
    )


def test_curves_against_steps_and_time(tmp_path: Path, toy_dataset: DatasetInfo) -> None:
    curves = read_curves(_run(tmp_path, "a"))
    ade = curves.val["val_ade"]
    assert [s for s, _, _ in ade] == [4, 8, 12]
    times = [t for _, t, _ in ade]
    assert times == sorted(times) and times[0] > 0
    assert {"train_loss_step", "lr"} <= set(curves.train)
    with pytest.raises(CftrajError, match="no logs"):
        read_curves(tmp_path)


def test_plot_curves_command(tmp_path: Path, toy_dataset: DatasetInfo, capsys) -> None:
    from cftraj.cli import main

    a, b = _run(tmp_path, "a"), _run(tmp_path, "b")
    out = tmp_path / "fig.png"
    assert main(["plot", "curves", str(a), str(b), "--out", str(out), "--labels", "x,y"]) == 0
    assert out.stat().st_size > 5000
    assert main(["plot", "curves", str(a), "--out", str(out), "--labels", "x,y"]) == 2
    assert "2 labels for 1 runs" in capsys.readouterr().err
    assert main(["plot", "curves", str(a), "--out", str(out), "--metric", "val_nope"]) == 2


def _gail_run(folder: Path, rounds: int = 40) -> Path:
    """A run folder whose log is what the GAIL trainer writes (one row per round)."""
    from cftraj.train.gail import LOG_FIELDS

    log = folder / "logs" / "version_0"
    log.mkdir(parents=True)
    lines = [",".join(LOG_FIELDS)]
    for r in range(rounds):
        val = f"{5 - r / rounds:.3f},{r * 0.5:.2f}" if (r + 1) % 10 == 0 else ","
        acc, off = 0.5 + r / 200, 0.5 - r / 200
        lines.append(f"{r},{r * 0.5:.2f},0.6,{acc:.3f},-0.7,0.2,{off:.3f},{val}")
    (log / "metrics.csv").write_text("\n".join(lines) + "\n")
    return folder


def test_gail_rounds_are_read_and_drawn_in_a_second_row(tmp_path: Path, monkeypatch) -> None:
    import cftraj.viz.curves as curves_mod
    from cftraj.cli import main

    run = _gail_run(tmp_path / "gail")
    curves = read_curves(run)
    assert [s for s, _, _ in curves.val["val_ade"]] == [10, 20, 30, 40]
    assert {"disc_acc", "offroad_rate", "collision_rate", "policy_loss"} <= set(curves.train)
    assert curves.train["disc_acc"][-1] == (40, 19.5, 0.695)

    drawn = {}

    def keep(fig, path):
        drawn["axes"] = fig.axes
        return Path(path)

    monkeypatch.setattr(curves_mod, "save_figure", keep)
    out = tmp_path / "g.png"
    assert main(["plot", "curves", str(run), "--out", str(out), "--reference", "cv=4.2"]) == 0
    axes = drawn["axes"]
    assert len(axes) == 6 and axes[3].get_title() == "discriminator accuracy"
    assert [len(ax.lines) for ax in axes] == [2, 2, 1, 1, 1, 1]  # the reference line, twice
    assert "policy_loss" in axes[2].get_legend().get_texts()[0].get_text()


def test_a_bad_reference_line_is_refused(tmp_path: Path, capsys) -> None:
    from cftraj.cli import main

    run = _gail_run(tmp_path / "gail")
    for bad in ("4.2", "cv=", "cv=nan", "=3"):
        args = ["plot", "curves", str(run), "--out", str(tmp_path / "x.png")]
        assert main([*args, "--reference", bad]) == 2
        assert "--reference" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()
