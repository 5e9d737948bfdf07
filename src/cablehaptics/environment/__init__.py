"""The virtual environment (Section IV-B): shapes, penalty contacts and scenes.

A shape has a signed distance g (negative inside) and a unit outward normal n; its contact force is
eq. (25), f_c = -K_c n g while g < 0, and its normal damping c_w n n^T enters eq. (26). A
:class:`Scene` sums the contacts of its objects and holds the non-contact force f_g and the virtual
mass m_p and damping c of the admittance model.
"""

from .box import Box
from .capsule import Capsule
from .cylinder import Cylinder
from .mesh import Mesh, check_watertight, load_mesh
from .movable import Body
from .moving import Motion
from .plane import Plane
from .proxy import BodyState, World, WorldContact
from .scene import Scene, SceneContact, builtin_scene, builtin_scene_names, load_scene
from .shape import Shape
from .sphere import Sphere

__all__ = [
    "Body",
    "BodyState",
    "Box",
    "Capsule",
    "Cylinder",
    "Mesh",
    "Motion",
    "Plane",
    "Scene",
    "SceneContact",
    "Shape",
    "Sphere",
    "World",
    "WorldContact",
    "builtin_scene",
    "builtin_scene_names",
    "check_watertight",
    "load_mesh",
    "load_scene",
]
