"""The campaign's figures drawn the cheaper way show what they showed: the same panels, lines,
scales, labels and legends, minor ticks on the log axes at 2 and 5 of each decade, no text
through mathtext, and PNG files whose pixels do not depend on the faster compression."""
import re

import numpy as np
import pytest

from harness.experiment.runner import write_result_csv

T = np.linspace(0.0, 1.0, 501)


@pytest.fixture(scope="module")
def report():
    """The figures' module, imported by the tests that draw (matplotlib: not at collection)."""
    from harness.studies import report
    return report


def _run(report, out_dir, scenario, mode, coupling, error_m):
    """A saved run whose tip is error_m off the reference along x (a result.csv and its row)."""
    run_id = f"{scenario}-{mode}-{coupling}"
    names = report.DRAWN_COLUMNS
    data = np.zeros(len(T), dtype=[(n, np.float64) for n in names])
    data["time"] = T
    data["controller.x_ref"] = 0.5 + 0.1 * np.cos(T)
    data["controller.y_ref"] = 0.2 + 0.1 * np.sin(T)
    data["plant.x"] = data["controller.x_ref"] + error_m
    data["plant.y"] = data["controller.y_ref"]
    for i in (1, 2, 3):
        data[f"controller.IN[{i}]"] = 0.01 * i * (1 + 0.1 * np.sin(T))
    (out_dir / "runs" / run_id).mkdir(parents=True)
    write_result_csv(out_dir / "runs" / run_id / "result.csv", data)
    return {"scenario": scenario, "controller": mode, "coupling": coupling, "mode": mode,
            "run_id": run_id, "step_s": 1e-4, "diverged": False, "diverged_at_s": None,
            "start": "rest", "settle_s": 0.1}


@pytest.fixture
def drawn(report, tmp_path):
    """The pulse figure of two controllers (each with its undisturbed run), its Figure."""
    runs = [_run(report, tmp_path, s, m, c, e * (3 if s == "pulse" else 1))
            for s in ("none", "pulse")
            for m, c, e in (("afcafl", "strong", 1e-6 * (1 + T)), ("pd", "loose", 1e-2 * T))]
    path = report.plot_scenario(tmp_path, "pulse", report.figure_runs(runs, "pulse"))
    return path, report._FIGURES[(12, 11)]


def test_the_scenario_figure_shows_its_panels_lines_and_legends(drawn):
    path, fig = drawn
    assert path.exists()
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == ["(a) actual and desired trajectory",
                      "(b) track error |tip - reference| (mm, log scale)", "",
                      "(c) disturbance error |tip - tip with no disturbance| (mm, log scale)",
                      "(d) IN1", "(e) IN2", "(f) IN3"]
    ax_xy, ax_err, ax_leg, ax_dist, *ax_in = fig.axes
    assert [ax.get_yscale() for ax in fig.axes] == ["linear", "log", "linear", "log",
                                                   "linear", "linear", "linear"]
    # (a) both controllers and the reference; (b), (c) one line each (and the settle time)
    assert len(ax_xy.lines) == 3 and len(ax_err.lines) == 3 and len(ax_dist.lines) == 3
    assert [ax.get_ylabel() for ax in (ax_xy, ax_err, ax_dist, *ax_in)] == \
        ["y (m)", "mm", "mm", "kg m\u00b2", "kg m\u00b2", "kg m\u00b2"]
    legend = [t.get_text() for t in ax_leg.get_legend().get_texts()]
    assert legend == ["AFCAFL diagonal IN, loop solved", "PD baseline",
                      "settle time 0.1 s (settled error: t >= it)"]
    assert all(ax.get_legend() is not None for ax in (ax_xy, *ax_in))
    # the disturbance error is the run against its undisturbed one: 2 x 1e-6 (1 + t) mm ...
    assert ax_dist.lines[0].get_ydata() == pytest.approx(2e-3 * (1 + T), rel=1e-9)


def test_log_axes_have_minor_ticks_at_2_and_5(drawn):
    _, fig = drawn
    for ax in (fig.axes[1], fig.axes[3]):
        lo, hi = ax.get_ylim()
        minor = ax.yaxis.get_minorticklocs()
        mantissa = np.round(minor / 10.0 ** np.floor(np.log10(minor)), 6)
        assert set(mantissa) == {2.0, 5.0}
        decades = np.log10(hi) - np.log10(lo)
        assert len(minor) >= 2 * np.floor(decades)  # every decade has both


def test_no_text_goes_through_mathtext(report, drawn):
    """The log axes' labels are matplotlib's, in plain text: 10\u207b\u2076, not $10^{-6}$."""
    _, fig = drawn
    fig.canvas.draw()
    texts = [t.get_text() for t in fig.findobj(lambda a: hasattr(a, "get_text"))]
    assert texts and not [t for t in texts if "$" in t]
    decades = [t.get_text() for t in fig.axes[1].yaxis.get_majorticklabels() if t.get_text()]
    assert decades and all(re.fullmatch("10\u207b?[\u2070\u00b9\u00b2\u00b3\u2074-\u2079]+", t)
                           for t in decades)
    assert report.PlainLogFormatter(labelOnlyBase=False)(2e-3) == "2\u00d710\u207b\u00b3"


def test_the_faster_compression_keeps_the_pixels(report, tmp_path):
    from matplotlib.figure import Figure
    from matplotlib.image import imread
    fig = Figure(figsize=(3, 2))
    ax = fig.add_subplot()
    ax.semilogy(T, 1e-3 + T ** 3, label="a line")
    ax.legend()
    fig.savefig(tmp_path / "default.png", dpi=report.FIGURE_DPI)
    fig.savefig(tmp_path / "fast.png", **report.SAVE_OPTIONS)
    assert report.SAVE_OPTIONS["pil_kwargs"]["compress_level"] < 6  # PIL's default
    assert (imread(tmp_path / "default.png") == imread(tmp_path / "fast.png")).all()
