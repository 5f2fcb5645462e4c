"""``copskin sensors``: the module table and the figures."""

import numpy as np
import pytest

from copskin.analysis import sensor_plots
from copskin.cli import main
from copskin.tactile import xela


def test_module_table_rows():
    rows = sensor_plots.module_table()
    assert len(rows) == 18 and sum(r[3] for r in rows) == 368
    by_name = {r[0]: r for r in rows}
    assert by_name["index_tip"][1:4] == ("13", "uSCuAH", 30)
    assert by_name["palm_2"][4] == pytest.approx(7.205)
    assert by_name["thumb_middle"][4] == pytest.approx(4.6667)


def test_sensors_cli_writes_pngs(tmp_path, capsys):
    import matplotlib.image as mpimg

    assert main(["sensors", "--plot", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "index_proximal_b" in out and "368" in out
    for name in ("modules.png", "hand_modules.png", "cop.png"):
        path = tmp_path / name
        assert path.stat().st_size > 20_000
        img = mpimg.imread(path)
        assert img.shape[0] > 400 and img.shape[1] > 800
        assert float(img[..., :3].std()) > 0.02  # not a blank canvas
    assert not list(tmp_path.glob("*.tmp.png"))


def test_plot_cop_draws_and_validates():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tip = xela.fingertip()
    forces = 0.2 * tip.normals_np
    forces[3] *= 5.0  # the largest taxel force is 1 N
    res = type("R", (), {"force": np.array([0.0, 0.0, -2.0]), "point": tip.positions_np[3],
                         "active": True})()
    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    scale = sensor_plots.plot_cop(ax, tip, forces, res)
    # CoP arrow 3 pitches per 2 N vs largest taxel arrow 1.2 pitches per 1 N: the shorter wins
    assert scale == pytest.approx(min(3.0 * tip.pitch / 2.0, 1.2 * tip.pitch / 1.0))
    assert len(ax.collections) >= 4  # taxel points, taxel arrows, CoP cross, CoP arrow
    with pytest.raises(ValueError, match="taxel_forces"):
        sensor_plots.plot_cop(ax, tip, forces[:10], res)
    plt.close(fig)
