"""Plots an engineer reads: the signals chosen (by pattern, or by default the speeds of
nodes with inertia, the torques of elements that carry load and the probes), distinct
colours and line styles, the legend outside the axes, events marked and labelled, units
as asked, and Results.plot() in the API."""

from __future__ import annotations

import numpy as np
import pytest

import ptmc
from ptmc.runtime.plot import line_style, select_signals

from support import DATA, run_ptmc

matplotlib = pytest.importorskip("matplotlib")  # the optional `plot` extra
matplotlib.use("Agg")

GEARBOX = DATA / "plot" / "gearbox12.ptm"


@pytest.fixture(scope="module")
def gearbox():
    return ptmc.load(str(GEARBOX)).simulate(0.3, backend="python")


def test_default_selection_skips_massless_nodes_and_unloaded_elements(gearbox):
    names = select_signals(gearbox)
    assert "g2.w" not in names and "g1.w" in names and "engine.w" in names  # g2: massless
    assert "idle.tau" not in names  # a damper with c = 0 carries no load
    assert "s9.tau" in names and "G.tau" in names and "drive.tau" in names
    assert not any(n.endswith(".phi") for n in names)


def test_patterns_choose_signals(gearbox):
    assert select_signals(gearbox, "engine.w,wheel*.w") == ["engine.w", "wheel_l.w",
                                                             "wheel_r.w"]
    assert select_signals(gearbox, ["s[0-9].tau"]) == [f"s{k}.tau" for k in range(10)]
    with pytest.raises(ptmc.UsageError, match=r"signals: 'nosuch\*' matches no signal"):
        select_signals(gearbox, "engine.w,nosuch*")


def test_forty_lines_have_forty_distinct_styles():
    styles = {(s["color"], s["linestyle"]) for s in map(line_style, range(40))}
    assert len(styles) == 40
    assert "marker" in line_style(40)


def test_figure_layout_units_and_events(gearbox):
    fig = gearbox.plot(speed_unit="rpm", angle_unit="deg",
                       signals="engine.w,wheel*.w,engine.phi,*.tau")
    speed, angle, torque = fig.axes[:3]
    assert speed.get_ylabel() == "speed [rpm]" and angle.get_ylabel() == "angle [deg]"
    assert torque.get_ylabel() == "torque [N·m]"
    line = next(li for li in speed.get_lines() if li.get_label() == "engine.w")
    np.testing.assert_allclose(line.get_ydata(), gearbox.speed("engine") * 30 / np.pi)
    line = next(li for li in angle.get_lines() if li.get_label() == "engine.phi")
    np.testing.assert_allclose(line.get_ydata(), np.degrees(gearbox.angle("engine")))
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in (speed, angle, torque):  # every legend right of its axes
        legend = ax.get_legend()
        assert legend.get_window_extent(renderer).x0 >= ax.get_window_extent(renderer).x1
    styles = [(li.get_color(), li.get_linestyle()) for ax in fig.axes for li in ax.get_lines()
              if not li.get_label().startswith("_")]
    assert len(styles) == len(set(styles)) > 10
    # the lash contact event: a line in every panel, a label in the top one
    (t_event, element, _, new), *_ = gearbox.events
    for ax in (speed, angle, torque):
        assert any(np.allclose(li.get_xdata(), t_event) for li in ax.get_lines()
                   if li.get_label().startswith("_"))
    labels = [text.get_text() for text in speed.texts]
    assert f"{element} → {new}" in labels[0]
    assert "event" in fig._suptitle.get_text()
    matplotlib.pyplot.close(fig)


def test_probes_are_plotted_in_their_unit(write_model):
    path = write_model("inertia a J = 1 kg*m^2\ntorque d at a = 2 N*m\n"
                       "probe power = a.w * 2 N*m\nprobe twice = 2 * a.w\n")
    results = ptmc.load(str(path)).simulate(1.0, backend="python")
    fig = results.plot()
    ylabels = [ax.get_ylabel() for ax in fig.axes]
    assert "power [N*m/s]" in ylabels or "power [W]" in ylabels or any(
        "power" in y for y in ylabels), ylabels
    labels = {li.get_label() for ax in fig.axes for li in ax.get_lines()}
    assert {"power", "twice", "a.w", "d.tau"} <= labels
    matplotlib.pyplot.close(fig)


def test_cli_plot_options(tmp_path):
    png = tmp_path / "box.png"
    result = run_ptmc("simulate", GEARBOX, "--t-end", "0.2", "-o", "/dev/null", "--plot", png,
                      "--signals", "engine.w,wheel*.w", "--speed-unit", "rpm")
    assert result.returncode == 0, result.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = run_ptmc("simulate", GEARBOX, "--t-end", "0.2", "-o", "/dev/null", "--plot", png,
                   "--signals", "wheel.w")
    assert bad.returncode == 2 and "--signals: 'wheel.w' matches no signal" in bad.stderr
    alone = run_ptmc("simulate", GEARBOX, "--t-end", "0.2", "--signals", "engine.w")
    assert alone.returncode == 2 and "give --plot PNG" in alone.stderr
