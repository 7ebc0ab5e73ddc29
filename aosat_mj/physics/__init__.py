"""The physics of one spacecraft in MuJoCo: objects that own a world's MjModel and MjData.

``RigidPhysics`` flies the spacecraft with its payload stowed (or lumped): one rigid bus
with a wheel. ``LoosePhysics`` flies it with the bed of grains loose in the chamber. Both
present one interface to the control loop (``aosat_mj.simulator``): the bus's state, the
external wrenches, the commands held over a control period, MuJoCo's steps and their
health checks, and the books of momentum and energy. ``RigidPhysics.release`` turns the
one into the other, the angular momentum kept. Nothing else indexes MjData but these
objects and the state-setting functions (``aosat_mj.physics.state``).
"""

from aosat_mj.physics.loose import LoosePhysics
from aosat_mj.physics.options import set_contact_options, set_physics_options
from aosat_mj.physics.rigid import RigidPhysics, build_physics

__all__ = ["LoosePhysics", "RigidPhysics", "build_physics", "set_contact_options", "set_physics_options"]
