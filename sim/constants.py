"""Every physical constant of the simulator, named once with its reason.

Units: lengths in world units (one voxel edge is :data:`VOXEL` = 0.1), time in seconds, mass in
point masses (every voxel corner weighs :data:`POINT_MASS`). With gravity 9.81 and a control
step of 0.01 s, gravity x (control step)^2 / voxel is 9.8e-3, the same dimensionless ratio as
Evolution Gym (gravity 110, control step 30 x 1e-4 = 3e-3): a body falls, and a gait unfolds,
over the same number of control steps in both simulators. docs/simulator.md explains the model.
"""

from __future__ import annotations

import math

from morphbench.core import ACTION_HIGH, ACTION_LOW, H_ACT, RIGID, SOFT, V_ACT

SIM_VERSION = "1"
"""The version of the simulator's numerics, recorded with every run: bumped by any change that
can change a trajectory (a constant, the integration, contacts, actuation). The leaderboard never
ranks runs of different simulator versions together, and a run is not resumed across versions."""

VOXEL = 0.1
"""Edge length of a voxel in world units (Evolution Gym's convention)."""

GRAVITY = 9.81
"""Downward acceleration (world units / s^2); see the module docstring for why this value."""

CONTROL_DT = 0.01
"""Simulated time of one control step (s): 100 commands per simulated second."""

SUBSTEPS = 3
"""pymunk steps per control step. Three keep the fastest expected motion (a package falling
about 4 world units reaches ~0.09 per control step) below the contact radius per substep, so a
point cannot cross a terrain surface between two collision checks."""

SUBSTEP_DT = CONTROL_DT / SUBSTEPS
"""Time of one pymunk step (s)."""

SOLVER_ITERATIONS = 6
"""Chipmunk solver iterations per pymunk step: enough for the length limits and the contacts to
converge at this small substep (10 is pymunk's default for 60 Hz steps)."""

POINT_MASS = 1.0
"""Mass of every voxel corner point (Evolution Gym gives every point mass 1)."""

SOFT_EDGE_STIFFNESS = 1.0e4
"""Stiffness of a soft voxel's edge spring (force per world unit). Sets the time scale of the
body: a unit mass on this spring has angular frequency 100 rad/s, a period of about 6 control
steps, so actuators settle within 5 to 10 control steps. It is also close to the stability
limit of Chipmunk's explicit spring force at :data:`SUBSTEP_DT`: three times stiffer, rigid-heavy
designs blow up under bang-bang commands."""

EDGE_STIFFNESS_RATIO: dict[int, float] = {RIGID: 8.6e7 / 5e7, SOFT: 1.0, H_ACT: 6e7 / 5e7, V_ACT: 6e7 / 5e7}
"""Edge stiffness of each material relative to a soft edge: Evolution Gym's edge stiffnesses
(rigid 8.6e7, soft 5e7, actuators 6e7) divided by the soft one."""

DIAGONAL_STIFFNESS_RATIO: dict[int, float] = {
    RIGID: 4.3e7 / 5e7,
    SOFT: 1.25e7 / 5e7,
    H_ACT: 3e7 / 5e7,
    V_ACT: 3e7 / 5e7,
}
"""Diagonal stiffness of each material relative to a soft edge: Evolution Gym's diagonal
stiffnesses (rigid 4.3e7, soft 1.25e7, actuators 3e7) divided by its soft edge stiffness."""

DAMPING_RATIO = 1.75
"""Damping of every spring as a multiple of the critical damping of two point masses joined by
it. Chosen so that an actuator commanded from rest to 0.6 or 1.6 reaches its 0.75 / 1.25
limit in 5 to 10 control steps, Evolution Gym's measured settling time (a single voxel takes 5,
a 5 x 5 block 6 to 9; at 0.6 critical it took 2 to 4, at 2.0 up to 11). Chipmunk solves spring
damping implicitly, so this overdamping is unconditionally stable."""

EDGE_LIMITS = (0.75, 1.25)
"""Every edge's length stays within these fractions of its rest length, as Evolution Gym
projects it every substep; this is what caps an actuator's steady extension."""

RIGID_LIMITS = (0.97, 1.03)
"""Limits of the edges and diagonals of a rigid voxel (Evolution Gym's rigid edge projection;
the diagonals are limited too so a rigid voxel cannot shear)."""

ACTION_RANGE = (ACTION_LOW, ACTION_HIGH)
"""Commands are clipped to this range: target edge length as a fraction of rest length (the
action bounds every layer shares, :data:`morphbench.core.ACTION_LOW` and ``ACTION_HIGH``)."""

LIMIT_CORRECTION = 0.5
"""Fraction of a length-limit violation the solver removes per substep (Chipmunk error bias)."""

CONTACT_CORRECTION = 0.3
"""Fraction of a contact overlap the solver removes per substep (Chipmunk collision bias)."""

CONTACT_SLOP = 0.002
"""Overlap allowed at a resting contact (world units, 2 % of a voxel); Chipmunk's default of
0.1 is a whole voxel here."""

CONTACT_RADIUS = 0.035
"""Radius of the contact circle on each surface point (world units). Above 1.25 / 4 voxel so a
point of one body cannot slip between two points of another even when their edge is stretched
to its limit (two radii each side: 4 r > 1.25 voxel). Neighbouring points of one body stay
farther apart than 2 r (edges >= 0.075, diagonals >= 0.0707), so bodies collide with
themselves without any filtering."""

TERRAIN_CLEARANCE = 0.02
"""Point centres rest this far above the top (and below the bottom) of terrain (world units):
top and bottom contact segments are set back by CONTACT_RADIUS - TERRAIN_CLEARANCE, side
segments by the full radius. A one-cell-thick slab or peg is thus 0.14 thick for point centres,
more than any edge can stretch (1.25 voxel plus transient overshoot to about 1.31), so its end
can never slice between the two points of an edge that wraps around it (with the full radius
it could, at rest length). Side faces keep the exact geometry so a 5-wide robot still fits a
5-wide pipe. Bodies start this far above their grid placement, so a body placed on the terrain
starts in resting contact rather than overlapping it."""

FRICTION = 0.2
"""Coulomb friction coefficient of every contact (robot, objects, terrain): Evolution Gym's
dynamic friction. A travelling-wave biped still walks ~3 world units in 500 steps and an
inchworm climbs the 5-wide pipe by pressing its walls (docs/simulator.md)."""

SHAPE_FRICTION = math.sqrt(FRICTION)
"""Friction given to each pymunk shape: Chipmunk multiplies the two shapes' values."""

LINEAR_DRAG = 0.03
"""Viscous drag rate (1/s): Evolution Gym's drag of 0.1 v per unit of its time, in our time
units (its control step is 3e-3, ours 1e-2); it barely matters but keeps idle bodies still."""

INSTABILITY_STRAIN = (0.5, 1.6)
"""An edge shorter or longer than these fractions of its rest length, well outside what the
length limits allow, means the solver has lost the body: reported as an instability."""

DIAGONAL_INSTABILITY_STRAIN = (0.35, 1.6)
"""A voxel diagonal outside these fractions of its rest length means the voxel has folded flat
(diagonals are not length-limited except in rigid voxels): reported as an instability."""

MAX_MAGNITUDE = 1.0e6
"""A coordinate (world units) or velocity component (world units / s) beyond this in magnitude
means the simulation has blown up (free fall takes 10^5 s to reach it). Tested before the
strains are squared, so an exploding state is reported instead of overflowing."""

DEFORMATION_CHECK_INTERVAL = 5
"""Control steps between two deformation checks (strain and inverted voxels); a non-finite state
is checked after every step. A lost body stays lost, so a deformation instability is reported
at most 0.05 s late, while checking every step would cost a quarter of a 5 x 5 robot's step."""

DIAGONAL_LIMITS = (0.5, 1.5)
"""Length limits of the diagonals of non-rigid voxels (fractions of rest length): wide enough
for any actuation and ordinary shear, tight enough that a soft voxel cannot be sheared flat."""
