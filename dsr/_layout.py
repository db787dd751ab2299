"""Slots of the small arrays that :func:`dsr.render` hands to the image kernel.

A numba-free module (like ``dsr._counters``), so that the wrapper (``dsr.rendering``), the scene
(``dsr.scene``) and the kernels (``dsr._kernels``) share one definition without importing numba
at ``import dsr``.  numba freezes these numbers into the kernels it caches, keyed on
``_kernels.py``: renumbering them here needs that file touched too (``tests/dsr/test_dsr_package.py``
checks every layout is 0 … N-1 without gaps).

The kernel takes seven arguments instead of thirty loose ones:
``render_image(field, params, flags, samples, shading, work, out)`` with
``field = (values, flat, occupancy)``, ``params`` (float64, ``P_*``), ``flags`` (int64,
``F_*``), ``samples = (offsets, weights)``, ``shading = (lights, material)`` (rows ``L_*``,
slots ``M_*``), ``work = (rows, spans, tiles)`` and ``out = (rgba, depth, normals, hit, counters)``.
"""

#: Light kinds, in the order of their codes (column ``L_KIND`` of the light table).
LIGHT_KINDS = ("headlight", "directional", "point")
LIGHT_HEAD = 0
LIGHT_DIRECTIONAL = 1
LIGHT_POINT = 2

# Columns of the (L, NLIGHT) light table.
L_KIND = 0
L_VEC = 1  # 3: the direction the light travels (directional) or its position (point)
L_RGB = 4  # 3: colour * intensity
L_SHADOWS = 7  # 1.0 when the light casts shadows
NLIGHT = 8

# Slots of the (NMATERIAL,) material array.
M_AMBIENT = 0
M_DIFFUSE = 1
M_SPECULAR = 2
M_EXPONENT = 3
M_COLOUR = 4  # 3
M_BACK = 7  # 3
M_SPECULAR_COLOUR = 10  # 3
NMATERIAL = 13

# Slots of the float64 parameter array.
P_ORIGIN = 0  # 3: world position of voxel (0, 0, 0)
P_SPACING = 3  # 3: world size of a cell
P_CAM = 6  # 13: eye, forward, half_right, half_up, parallel flag (Camera.image_plane)
P_ISO = 19
P_SHADOW_BIAS = 20  # world units
P_BACKGROUND = 21  # 4: RGBA in [0, 1]
NPARAMS = 25

# Slots of the int64 flag array.
F_NBX = 0  # occupancy blocks along x
F_NBXY = 1  # occupancy blocks per z-layer
F_SHIFT = 2  # log2 of the block edge in cells
F_BOX = 3  # 6: voxel box (lo0, lo1, lo2, hi0, hi1, hi2) of the transverse cells
F_ROW0 = 9  # the image row that row 0 of the outputs holds
F_EXACT = 10  # 1: method="exact"
F_RGBA = 11  # 1: shade an image
F_NORMALS = 12  # 1: write the normals output
NFLAGS = 13
