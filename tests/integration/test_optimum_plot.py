"""The optimisation result's plot(): the optimal and the initial law, the verification runs, the limits drawn."""
import numpy as np
from matplotlib.figure import Figure

from prototype.optimize import optimize


def test_optimisation_result_plot(tmp_path):
    # a short optimisation (3 SLSQP iterations, no polish) verified on multibody: the figure, not the optimum
    res = optimize("paper", max_iterations=3, polish_iterations=0)
    fig = res.plot(tmp_path / "optimum.png")
    assert isinstance(fig, Figure) and (tmp_path / "optimum.png").stat().st_size > 0
    assert len(fig.axes) == 6  # angle, speed, acceleration, jerk; motor torque and grid power of the runs
    # the optimal law drawn is the result's cam, in degrees, over one cycle
    line = fig.axes[0].get_lines()[1]
    t = np.asarray(line.get_xdata())
    assert np.allclose(line.get_ydata(), np.degrees(res.cam.sample(t)[0]))
    # the torque limit of the optimisation is drawn at +- its value
    levels = sorted({float(ln.get_ydata()[0]) for ln in fig.axes[4].get_lines() if ln.get_linestyle() == "--"})
    assert np.allclose(levels, [-res.limits.torque, res.limits.torque])
