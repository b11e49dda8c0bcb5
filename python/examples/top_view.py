"""Solve scenario 1 and plot the top view (x east, y north) with matplotlib.

    python python/examples/top_view.py [scenario.json] [out.png]
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import ctp

root = Path(__file__).resolve().parents[2]
path = sys.argv[1] if len(sys.argv) > 1 else root / "scenarios" / "scenario1.json"
out = sys.argv[2] if len(sys.argv) > 2 else "top_view.png"

sc = ctp.Scenario.load(path)
res = ctp.solve(sc)  # the pipeline of `ctp solve`, same figures
print(res)
for v in res.vehicles:
    print(f"{v['name']}: T = {v['arrival_s']:.2f} s, damage = {v['damage']:.4f}")

d = sc.to_dict()  # geometry of the scenario, SI units
fig, ax = plt.subplots(figsize=(7, 7))
for th in d["threats"]:  # hemispheres: footprint on the ground (smaller aloft)
    ax.add_patch(plt.Circle(th["center"][:2], th["radius"], color="tab:red", alpha=0.25))
for z in d["no_fly_zones"]:
    ax.add_patch(plt.Circle(z["center"], z["radius"], color="0.4", alpha=0.35))
for r in d["radars"]:
    ax.plot(*r["position"][:2], "k^")
for t in d["targets"]:
    ax.plot(*t["position"][:2], "r*", ms=12)
for name in sc.vehicle_names:
    s = res.samples(name)  # numpy arrays: t, x, y, h, v, gamma, psi, mu, n_x, n_h
    ax.plot(s["x"], s["y"], label=name)
    ax.plot(s["x"][0], s["y"][0], "ko", ms=4)
ax.set_aspect("equal")
ax.set_xlabel("x (m, east)")
ax.set_ylabel("y (m, north)")
ax.set_title(f"{sc.name}: J = {res.objective:.4f}")
ax.legend()
fig.savefig(out, dpi=120, bbox_inches="tight")
print(f"top view written to {out}")
