"""The layout of a packed scene: one flat float buffer shared by the kernels (no code here).

A packed scene holds :data:`ROW` floats per object, then an extension block (the world state of
:mod:`._world`: rendering mode, time, proxy, bodies) of :data:`EXT_SIZE` floats at ``n * ROW``,
then variable-length data (mesh trees, motion scripts, bodies) addressed by offsets stored as
floats. Rows of one object:

- ``[KIND]``: the shape code (``Shape.code``; :data:`OTHER` for a shape evaluated in Python);
- ``[STIFFNESS]``, ``[DAMPING]``: K_c [N/m] and c_w [N s/m];
- ``[BOUND:BOUND + 4]``: a bounding sphere (centre [m] in the object's own frame, squared radius
  [m^2]; ``inf`` for unbounded objects);
- ``[MU_S]``, ``[MU_D]``: static and dynamic Coulomb friction coefficients;
- ``[POSED]``: 0 if the parameters are in the base frame, 1 if they are in the object's frame
  whose pose is ``[POSE:POSE + 12]`` (translation t [m], then R row by row, p_base = R p + t);
  ``[PREV:PREV + 12]`` is the pose of the previous control step (moving and movable objects);
- ``[MOTION]``: offset of the object's motion script, -1 if static; ``[BODY]``: offset of its
  rigid-body block, -1 if not movable;
- ``[PARAM:PARAM + NPARAM]``: the shape's own parameters.
"""

from __future__ import annotations

OTHER = -1.0
ROW = 48
KIND = 0
STIFFNESS = 1
DAMPING = 2
BOUND = 3
MU_S = 7
MU_D = 8
POSED = 9
POSE = 10
PREV = 22
MOTION = 34
BODY = 35
PARAM = 36
NPARAM = ROW - PARAM

# The extension block at n * ROW (the world state, see ._world).
E_RENDER = 0  # 0: penalty (eq. 25), 1: proxy
E_TIME = 1  # scene time [s]
E_PROXY = 2  # proxy position, base frame [m] (3)
E_STICK = 5  # 1 while the proxy sticks (static friction)
E_INIT = 6  # 1 once the proxy was placed
E_BODIES = 7  # number of movable bodies
E_BODY0 = 8  # offset of the first body block
E_DYNAMIC = 9  # 1 if an object moves (scripted or movable)
E_GRAVITY = 10  # gravity acceleration of the movable bodies, base frame [m/s^2] (3)
E_SUBSTEPS = 13  # body integration sub-steps per control step
E_PLANES = 14  # number of proxy constraint planes of the last step
E_NORMALS = 15  # their normals (3 x 3) and object indices (3) [15:27]
E_OBJ = 24
E_FORCE = 27  # the contact force on the user of the last step [N] (3)
E_SIZE = 32
