from famnn.sim.studies.plots import plot_model

FIGURES = ("association.png", "boxes_famnn1.png", "boxes_famnn2.png")


def test_plot_model_draws_the_figures_of_train_reproducibly(model, tmp_path):
    plot_model(model, tmp_path / "a")
    plot_model(model, tmp_path / "b")
    for name in FIGURES:
        a, b = (tmp_path / d / name for d in "ab")
        assert a.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and a.read_bytes() == b.read_bytes(), name
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == sorted(FIGURES)
