"""ctp.plot: the 3-D scene of a solution with matplotlib (Result.plot_3d).

The same scene as `ctp plot`'s view_3d.svg (after the paper's Figs 2 and
4): threat hemispheres, no-fly cylinders, radars, targets, AAR boxes and
each trajectory with its initial point, release point and time marks.
Lengths in km, x east, y north, h up.
"""

import math

import numpy as np


def _nice_step(span, n):
    raw = span / n
    p = 10 ** math.floor(math.log10(raw))
    m = raw / p
    return (1 if m < 1.5 else 2 if m < 3.5 else 5 if m < 7.5 else 10) * p


def plot_3d(scene, vehicles, ax=None):
    """Draw `scene` (geometry, metres) and `vehicles` ([(name, samples)])
    into `ax` (a 3-D axes; a new figure when None); return the figure."""
    import matplotlib.pyplot as plt

    if ax is None:
        fig = plt.figure(figsize=(10, 8))
        ax = fig.add_subplot(projection="3d")
    else:
        fig = ax.figure
    km = 1e-3
    top = max(
        [0.5]
        + [float(np.nanmax(s["h"])) * km for _, s in vehicles]
        + [(t["center"][2] + t["radius"]) * km for t in scene["threats"]]
    ) * 1.08
    u = np.linspace(0, 2 * np.pi, 37)
    for t in scene["threats"]:
        phi = np.linspace(0, np.pi / 2, 10)
        uu, pp = np.meshgrid(u, phi)
        c, r = t["center"], t["radius"]
        x = (c[0] + r * np.cos(pp) * np.cos(uu)) * km
        y = (c[1] + r * np.cos(pp) * np.sin(uu)) * km
        z = np.maximum(c[2] + r * np.sin(pp), 0) * km
        ax.plot_surface(x, y, z, color="tab:red", alpha=0.25, linewidth=0)
        ax.text(c[0] * km, c[1] * km, (c[2] + r) * km, t["name"], color="tab:red")
    for zn in scene["no_fly_zones"]:
        c, r = zn["center"], zn["radius"]
        uu, hh = np.meshgrid(u, np.array([0.0, top]))
        ax.plot_surface(
            (c[0] + r * np.cos(uu)) * km,
            (c[1] + r * np.sin(uu)) * km,
            hh,
            color="0.4",
            alpha=0.2,
            linewidth=0,
        )
        ax.text(c[0] * km, c[1] * km, top, zn["name"], color="0.3")
    for rd in scene["radars"]:
        p = rd["position"]
        ax.scatter([p[0] * km], [p[1] * km], [p[2] * km], marker="^", color="k", s=40)
        ax.text(p[0] * km, p[1] * km, p[2] * km, " " + rd["name"])
    for tg in scene["targets"]:
        p = tg["position"]
        ax.scatter([p[0] * km], [p[1] * km], [p[2] * km], marker="x", color="#aa003c", s=50)
        ax.text(p[0] * km, p[1] * km, p[2] * km, " " + tg["name"], color="#aa003c")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    t_max = max(float(s["t"][-1]) for _, s in vehicles)
    step = _nice_step(t_max, 6) if t_max > 0 else 1.0
    hw = scene["aar_half_widths"]
    for i, ((name, s), box) in enumerate(zip(vehicles, scene["aar"])):
        col = colours[i % len(colours)]
        x, y, h = s["x"] * km, s["y"] * km, s["h"] * km
        T = float(s["t"][-1])
        ax.plot(x, y, h, color=col, lw=2, label=f"{name} (T = {T:.1f} s)")
        ax.plot(x, y, np.zeros_like(h), color=col, lw=1, alpha=0.35)
        ax.scatter([x[0]], [y[0]], [h[0]], color=col, s=30)
        ax.scatter([x[-1]], [y[-1]], [h[-1]], color=col, edgecolor="k", marker="D", s=40)
        marks = np.arange(step, T - 0.25 * step, step)
        ax.scatter(np.interp(marks, s["t"], x), np.interp(marks, s["t"], y),
                   np.interp(marks, s["t"], h), color="k", s=6)
        c = box["center"]
        for sz in (-1, 1):
            bx = [c[0] + sx * hw[0] for sx in (-1, 1, 1, -1, -1)]
            by = [c[1] + sy * hw[1] for sy in (-1, -1, 1, 1, -1)]
            ax.plot(np.array(bx) * km, np.array(by) * km,
                    np.full(5, (c[2] + sz * hw[2]) * km), color=col, lw=1)
    ax.set_xlabel("x east (km)")
    ax.set_ylabel("y north (km)")
    ax.set_zlabel("h (km)")
    ax.set_zlim(0, top)
    # one scale on the ground; the altitude stretched to at least 0.4 of it
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    ground = max(x1 - x0, y1 - y0)
    ax.set_box_aspect((x1 - x0, y1 - y0, max(top, 0.4 * ground)))
    ax.set_title(f"{scene['name']}: 3-D view (time marks every {step:g} s)")
    ax.legend(loc="upper left")
    return fig
