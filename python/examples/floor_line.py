import matplotlib.pyplot as plt, polarad

scene = polarad.Scene.load("scenes/paper_room.toml", set={"materials.wall.fresnel_fraction": 0.6})
det = scene.solve().select("floor_line")                     # deterministic, 864 patches
mc = scene.mc(walks=1_000_000, seed=1).select("floor_line")  # Monte Carlo, with standard errors
x, e, m, se = det["positions"][:, 0], det["stokes"][:, 0], mc["stokes"][:, 0], mc["se"][:, 0]
print(f"max |MC - dense| / se = {(abs(m - e) / se).max():.2f}")
o = x.argsort()
plt.plot(x[o], e[o], "-", label="deterministic (864 patches)")
plt.errorbar(x[o], m[o], yerr=2 * se[o], fmt="o", ms=3, label="Monte Carlo ± 2 se (10⁶ walks)")
plt.xlabel("x along the floor line y = 0.5 (m)"); plt.ylabel("illuminance E (flux 1)"); plt.legend()
plt.title("paper room, a = 0.6"); plt.savefig("python_floor_line.png", dpi=110)
