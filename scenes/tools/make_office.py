#!/usr/bin/env python3
"""Writes scenes/office.toml: an open-plan office of 270 planar parts.

    python3 scenes/tools/make_office.py > scenes/office.toml

(scenes/office.toml is generated: edit this script, not that file.) A 7.2 m x 4.8 m x
2.8 m room; 8 desks (a top on four legs, 5 boxes each) in two rows of four, each row with
a low partition (a thin box) along its back edge; 2 steel cabinets near the back wall;
4 ceiling panels. 6 room quads + 44 boxes x 6 faces = 270 parts; the faces standing on
the floor are parts too, their covered points see nothing (docs/model.md eq. 52).
"""

desks = []
for row, y0 in enumerate([0.9, 2.9]):
    for col in range(4):
        x0 = 0.6 + col * 1.6
        desks.append((f"desk_{row}{col}", x0, y0))

out = []
w = out.append
w("\n".join(("# " + l).rstrip() for l in __doc__.strip().splitlines()))
w("""# What it shows: many parts (desks, legs, partitions, cabinets) that shadow each other,
# four luminaires, conductor cabinets (V != 0 near them) and varnished desks (weak Q, U).
# What to expect: `work_plane` 5 cm above the desk tops; `floor_line` runs
# under a row of desks (umbrae under the tops).
#
# How to run it:
#   polarad check scenes/office.toml
#   polarad mc scenes/office.toml --walks 1000000
#   polarad solve scenes/office.toml --method hierarchical --eps 1e-3

[mesh]
patch_size = 0.4

[materials.wall]
lambert = 0.7

[materials.ceiling]
lambert = 0.8

[materials.carpet]
lambert = 0.25

[materials.wood]
lambert = 0.4
fresnel_fraction = 0.2
ior = 1.5

[materials.fabric]
lambert = 0.5

[materials.steel]
lambert = 0.3
fresnel_fraction = 0.5
ior = [2.5, 3.4]
""")
L, W, H = 7.2, 4.8, 2.8

def quad(name, o, e1, e2, mat):
    w(f"""[[surfaces]]
name = "{name}"
type = "quad"
origin = {list(o)}
edge1 = {list(e1)}
edge2 = {list(e2)}
material = "{mat}"
""")

def box(name, lo, hi, mat):
    r = lambda v: [round(x, 4) for x in v]
    w(f"""[[surfaces]]
name = "{name}"
type = "box"
min = {r(lo)}
max = {r(hi)}
facing = "outside"
material = "{mat}"
""")

quad("floor", (0.0, 0.0, 0.0), (L, 0.0, 0.0), (0.0, W, 0.0), "carpet")
quad("ceiling", (0.0, 0.0, H), (0.0, W, 0.0), (L, 0.0, 0.0), "ceiling")
quad("wall_x0", (0.0, 0.0, 0.0), (0.0, W, 0.0), (0.0, 0.0, H), "wall")
quad("wall_xL", (L, 0.0, 0.0), (0.0, 0.0, H), (0.0, W, 0.0), "wall")
quad("wall_y0", (0.0, 0.0, 0.0), (0.0, 0.0, H), (L, 0.0, 0.0), "wall")
quad("wall_yW", (0.0, W, 0.0), (L, 0.0, 0.0), (0.0, 0.0, H), "wall")
for name, x0, y0 in desks:
    top_lo, top_hi = (x0, y0, 0.72), (x0 + 1.4, y0 + 0.8, 0.75)
    box(f"{name}_top", top_lo, top_hi, "wood")
    for k, (dx, dy) in enumerate([(0.03, 0.03), (1.32, 0.03), (0.03, 0.72), (1.32, 0.72)]):
        box(f"{name}_leg{k}", (x0 + dx, y0 + dy, 0.0), (x0 + dx + 0.05, y0 + dy + 0.05, 0.72), "wood")
for row, y in enumerate([1.7, 3.7]):
    box(f"partition_{row}", (0.6, y, 0.0), (6.6, y + 0.04, 1.3), "fabric")
for k, x in enumerate([0.3, 6.0]):
    box(f"cabinet_{k}", (x, 4.3, 0.0), (x + 0.9, 4.75, 1.9), "steel")
for k, (x, y) in enumerate([(1.5, 1.0), (4.5, 1.0), (1.5, 3.2), (4.5, 3.2)]):
    w(f"""[[luminaires]]
name = "panel_{k}"
type = "rectangle"
origin = [{x}, {y}, {H}]
edge1 = [0.0, 0.6, 0.0]
edge2 = [0.6, 0.0, 0.0]     # normal = edge1 x edge2 = -z (down)
flux = 1000.0
""")
w("""[[detectors]]
name = "floor_line"         # y = 1.3: under the first row of desks (tops at x = 0.6..2.0, 2.2..3.6, ...)
type = "points"
normal = [0.0, 0.0, 1.0]
points = [""" + ", ".join(f"[{0.2 + 0.4 * i:.1f}, 1.3, 0.0]" for i in range(17)) + """]

[[detectors]]
name = "work_plane"         # 0.8 m above the floor, up to the cabinets (y < 4.2)
type = "grid"
origin = [0.0, 0.0, 0.8]
edge1 = [7.2, 0.0, 0.0]
edge2 = [0.0, 4.2, 0.0]
counts = [12, 8]

[[detectors]]
name = "cabinet_front"      # on the floor in front of the steel cabinets
type = "points"
normal = [0.0, 0.0, 1.0]
points = [[0.75, 4.1, 0.0], [6.45, 4.1, 0.0]]
""")
print("\n".join(out))
