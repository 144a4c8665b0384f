import matplotlib.pyplot as plt, polarad

scene = polarad.Scene.load("scenes/paper_room.toml", set={"materials.wall.fresnel_fraction": 0.6})
det = scene.solve()                     # deterministic: 864 patches
mc = scene.mc(walks=1_000_000, seed=1)  # Monte Carlo, with standard errors
c = polarad.compare(det, mc)["components"]["I"]  # the statistics of `polarad compare`
print(f"I: max |z| = {c['max_abs_z']:.2f}, RMS difference {c['rms_diff_pct']:.3f}% of mean I")
d, m = det.select("floor_line"), mc.select("floor_line")
x = d["positions"][:, 0]; o = x.argsort()
plt.plot(x[o], d["stokes"][o, 0], "-", label="deterministic (864 patches)")
plt.errorbar(x[o], m["stokes"][o, 0], yerr=2 * m["se"][o, 0], fmt="o", ms=3, label="Monte Carlo ± 2 se (10⁶ walks)")
plt.xlabel("x along the floor line y = 0.5 (m)"); plt.ylabel("illuminance E (flux 1)"); plt.legend()
plt.title("paper room, a = 0.6"); plt.savefig("python_floor_line.png", dpi=110)
