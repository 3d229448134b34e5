"""What the held parts feel: wrist wrenches, grasp errors, contact forces, internal wrench.

All read from a MuJoCo ``MjData`` after ``mj_step`` (or ``mj_forward``) of a held-parts scene
(:func:`dualarm.robot.parts.build_scene`). World frame, N, N m, m, rad.

**Wrist wrench.** MuJoCo's ``force``/``torque`` sensors at a wrist give the wrench that the
arm (the parent body) exerts on the hand, in the sensor site's frame, the torque about the
site. Like an F/T sensor's driver, :func:`wrist_wrenches` compensates the hand's own weight
(the tool-mass compensation: the static load of the hand's subtree, mass ``m_h`` at its centre
of mass ``c_h``), so what it returns is the wrench the hand exerts on its part, the torque
about the tool point ``p``:

``f = R_s f_s + m_h g``, ``tau = R_s tau_s + (s - p) x R_s f_s + (c_h - p) x m_h g``

(``g`` the gravity vector, ``s`` the site's position). The hand's own inertial forces are not
compensated (they vanish at rest; during the motions here they are below 0.1 N).

**Internal wrench.** With the two grasp wrenches ``w_i = (f_i, tau_i)`` on one part, taken at
the grasp points ``g_i`` (the tool points), the part's net wrench about its centre ``c`` is
``G w``, ``G = [[I, 0, I, 0], [S(g_1 - c), I, S(g_2 - c), I]]``. The internal wrench is the
part of ``w`` that ``G`` does not see, ``w_int = (I - G^+ G) w``: forces and torques the hands
put into the part that do not move it. The **squeeze** is its force along the line between the
grasps, ``s = f_int,1 . u`` with ``u`` the unit vector from ``g_1`` to ``g_2``: positive when
the hands push the part together, negative when they pull it apart.
"""

from __future__ import annotations

import mujoco
import numpy as np

from dualarm.errors import InvalidInputError
from dualarm.robot import wrench_kernels as K
from dualarm.robot.model import DualArmModel
from dualarm.robot.parts import HeldParts, PegInHole
from dualarm.rotations import Array


def wrist_wrenches(dm: DualArmModel, data: mujoco.MjData, held: HeldParts) -> Array:
    """``(2, 6)``: ``[f, tau]`` (N, N m; world; torque about the tool point) on each part.

    Row ``i`` is the wrench that hand ``i + 1`` exerts on what it holds, its own weight
    compensated (see the module's docstring).
    """
    out = np.empty((2, 6))
    K.wrist_kernel(data.sensordata, data.site_xpos, data.site_xmat, data.subtree_com,
                   dm.model.opt.gravity, held.ids, held.hand_mass, out)
    return out


def payload_torques(dm: DualArmModel, data: mujoco.MjData, held: HeldParts,
                    out: Array | None = None) -> Array:
    """Joint torques ``(nv,)`` (N m) that hold the parts' weight through the hands.

    What a robot controller applies when it is told its payload: for each part of mass ``m``
    at centre of mass ``c``, ``tau = -J_h(c)^T m g`` with ``J_h(c)`` the translational Jacobian
    of the holding hand's body at ``c``; a part held by both hands is shared equally. One
    compiled call (:func:`~dualarm.robot.wrench_kernels.payload_kernel`, MuJoCo's ``mj_jac``
    from ``cdof``); written into ``out`` if given (e.g. ``data.qfrc_applied``).
    """
    m = dm.model
    tau = np.zeros(m.nv) if out is None else out
    if not (isinstance(tau, np.ndarray) and tau.shape == (m.nv,) and tau.dtype == np.float64
            and tau.flags.c_contiguous and tau.flags.writeable):
        raise InvalidInputError(
            f"out must be a writable, contiguous float64 array of shape ({m.nv},) (the "
            f"model's nv), got {getattr(tau, 'dtype', type(tau).__name__)} of shape "
            f"{getattr(tau, 'shape', None)}")
    K.payload_kernel(data.cdof, data.subtree_com, data.xipos, m.body_rootid, m.body_parentid,
                     m.body_dofnum, m.body_dofadr, m.dof_parentid, m.body_mass, m.opt.gravity,
                     held.loads, tau)
    return tau


def part_poses(data: mujoco.MjData, held: HeldParts) -> Array:
    """``(k, 7)``: each part's position (m) and orientation ``(w, x, y, z)``, world."""
    return np.concatenate([data.xpos[list(held.parts)], data.xquat[list(held.parts)]], axis=1)


def grasp_errors(dm: DualArmModel, data: mujoco.MjData, held: HeldParts) -> Array:
    """``(2, 2)``: each grasp's violation, position (m) and rotation angle (rad).

    How far the part sits from where its weld holds it in the hand: the grasp's slip.
    """
    out = np.empty((2, 2))
    K.grasp_kernel(dm.model.eq_data, data.xpos, data.xquat, data.xmat, held.ids, out)
    return out


def contact_forces(dm: DualArmModel, data: mujoco.MjData, held: HeldParts) -> Array:
    """Normal forces and penetration of the parts' contacts.

    Returns ``(3,)``: the normal force between the parts (N), between the parts and the world
    (N), and the deepest penetration of any part contact (m, >= 0).
    """
    m = dm.model
    part_bodies = set(held.parts)
    f6 = np.zeros(6)
    between = world = 0.0
    depth = 0.0
    for i in range(data.ncon):
        con = data.contact[i]
        b1 = int(m.geom_bodyid[con.geom1])
        b2 = int(m.geom_bodyid[con.geom2])
        in1, in2 = b1 in part_bodies, b2 in part_bodies
        if not (in1 or in2):
            continue
        mujoco.mj_contactForce(m, data, i, f6)
        fn = abs(float(f6[0]))
        if in1 and in2:
            between += fn
        else:
            world += fn
        depth = max(depth, -float(con.dist))
    return np.array([between, world, depth])


def part_contact(dm: DualArmModel, data: mujoco.MjData, held: HeldParts) -> Array:
    """Where the parts touch and how hard.

    Returns ``(6,)``: the force-weighted mean contact point (m) and the net contact force on
    the second part (the block; N, world); zeros without a contact between the parts.
    """
    m = dm.model
    if len(held.parts) < 2:
        return np.zeros(6)
    second = held.parts[1]
    parts = set(held.parts)
    f6 = np.zeros(6)
    point = np.zeros(3)
    force = np.zeros(3)
    total = 0.0
    for i in range(data.ncon):
        con = data.contact[i]
        b1 = int(m.geom_bodyid[con.geom1])
        b2 = int(m.geom_bodyid[con.geom2])
        if not (b1 in parts and b2 in parts):
            continue
        mujoco.mj_contactForce(m, data, i, f6)
        fw = con.frame.reshape(3, 3).T @ f6[:3]  # on geom2, world
        if b2 != second:
            fw = -fw
        fn = abs(float(f6[0]))
        point += fn * con.pos
        total += fn
        force += fw
    if total > 0.0:
        point /= total
    return np.concatenate([point, force])


def internal_wrench(w: Array, g1: Array, g2: Array, c: Array) -> tuple[Array, float]:
    """The internal wrench of hand 1 (``(6,)``, N and N m) and the squeeze (N).

    ``w``: ``(2, 6)`` grasp wrenches on one part (world, torques about ``g1`` and ``g2``);
    ``c``: the part's centre. See the module's docstring.
    """
    out = np.empty(7)
    K.internal_kernel(np.ascontiguousarray(w, dtype=np.float64), np.asarray(g1, np.float64),
                      np.asarray(g2, np.float64), np.asarray(c, np.float64), out)
    return out[:6].copy(), float(out[6])


def _insertion(data: mujoco.MjData, held: HeldParts) -> Array:
    scene = held.scene
    out = np.full(2, np.nan)
    if isinstance(scene, PegInHole):
        K.insertion_kernel(data.xpos, data.xmat, held.parts[0], held.parts[1],
                           scene.peg_length, held.mouth, out)
    return out


def insertion_depth(data: mujoco.MjData, held: HeldParts) -> float:
    """How deep the peg's tip is in the hole (m): along the hole's axis from the mouth.

    Negative while the tip is above the mouth; ``scene.depth`` at the bottom; NaN for the box.
    """
    return float(_insertion(data, held)[0])


def lateral_offset(data: mujoco.MjData, held: HeldParts) -> float:
    """Distance (m) of the peg's tip from the hole's axis (NaN for the box)."""
    return float(_insertion(data, held)[1])


def measure(dm: DualArmModel, data: mujoco.MjData, held: HeldParts,
            out: Array | None = None) -> Array:
    """Everything above but the contacts, in one compiled call (what the loop records).

    Returns ``(OUT_SIZE,)`` (:data:`dualarm.robot.wrench_kernels.OUT_SIZE`): the wrist
    wrenches (0-11, as :func:`wrist_wrenches`), the grasp errors (12-15), the part poses
    (16-29; the second NaN for the box), the internal wrench and squeeze (30-36, the box;
    NaN for the peg) and the insertion depth and lateral offset (37-38, the peg; NaN for the
    box).
    """
    res = np.empty(K.OUT_SIZE) if out is None else out
    scene = held.scene
    length = scene.peg_length if isinstance(scene, PegInHole) else 0.0
    K.measure_tick(data.sensordata, data.site_xpos, data.site_xmat, data.subtree_com,
                   data.xpos, data.xquat, data.xmat, dm.model.eq_data, dm.model.opt.gravity,
                   held.ids, held.hand_mass, length, held.mouth, res)
    return res


__all__ = [
    "contact_forces", "grasp_errors", "insertion_depth", "internal_wrench", "lateral_offset",
    "measure", "part_contact", "part_poses", "payload_torques", "wrist_wrenches",
]
