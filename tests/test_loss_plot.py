"""The mapping loss plot's log axis spans what the terms reach, not one outlier's decades."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from warpsplat.mapping.outputs import log_axis_limits, plot_losses


def _rows(n: int = 35) -> list[dict]:
    """Loss rows as the mapper logs them; the scale-ratio term starts at 3e-7, then stays above 1e-4 (the demo)."""
    rng = np.random.default_rng(0)
    rows = []
    for i in range(n):
        rows.append({"iteration": i + 1, "frames_added": i + 1, "gaussians": 100 * i, "rgb": 0.2 - 0.002 * i,
                     "depth": 0.006 + 0.001 * rng.random(), "semantic": 0.8 - 0.01 * i, "total": 0.3 - 0.004 * i,
                     "scale_ratio": 3e-7 if i == 0 else 2e-4 + 0.01 * rng.random(), "seconds": 1.0})
    return rows


def test_the_axis_leaves_out_a_lone_outlier_and_says_so():
    values = np.array([[r[k] for k in ("rgb", "depth", "semantic", "total", "scale_ratio")] for r in _rows()])
    bottom, top, below = log_axis_limits(values)
    assert 1e-4 < bottom < values[values > 1e-6].min()  # every value but the outlier is on the axis
    assert below == 1 and top == 2 * values.max()
    assert log_axis_limits(np.array([0.0, np.nan])) == (0.1, 10.0, 0)  # nothing to draw: a plain decade


def test_the_loss_plot_uses_those_limits(tmp_path, monkeypatch):
    seen = {}
    save = Figure.savefig

    def recording(fig, *args, **kwargs):
        seen["ylim"], seen["ylabel"] = fig.axes[0].get_ylim(), fig.axes[0].get_ylabel()
        return save(fig, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", recording)
    path = plot_losses(tmp_path / "losses.png", _rows(), [{"iteration": 1}])
    assert path.is_file()
    assert seen["ylim"][0] > 1e-4 and "1 value(s) below the axis" in seen["ylabel"]
