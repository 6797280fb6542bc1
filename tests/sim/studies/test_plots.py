import pytest

from famnn.hw.timing import congestion
from famnn.sim.studies.plots import plot_congestion, plot_model
from tests.hw.test_verilog import write_heatmap

FIGURES = ("association.png", "boxes_famnn1.png", "boxes_famnn2.png")


def test_plot_model_draws_the_figures_of_train_reproducibly(model, tmp_path):
    plot_model(model, tmp_path / "a")
    plot_model(model, tmp_path / "b")
    for name in FIGURES:
        a, b = (tmp_path / d / name for d in "ab")
        assert a.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and a.read_bytes() == b.read_bytes(), name
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == sorted(FIGURES)


def test_plot_congestion_draws_a_report_and_refuses_one_without_a_map(tmp_path):
    write_heatmap(tmp_path / "heat", 2)
    report = {
        "device": "LFE5U-85F-6",
        "router": "router2",
        "by_seed": {"1": {"finished": True, **congestion(tmp_path)}},
    }
    plot_congestion(report, tmp_path / "a.png")
    plot_congestion(report, tmp_path / "b.png")
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()
    assert (tmp_path / "a.png").stat().st_mode & 0o777 == 0o644  # readable by another user, as every output
    with pytest.raises(ValueError, match="no heatmap"):
        plot_congestion({"device": "x", "by_seed": {"1": {"finished": False}}}, tmp_path / "c.png")
