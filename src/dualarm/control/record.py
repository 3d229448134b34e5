"""Recording a closed-loop robot run: one row per control tick, saved atomically."""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from dualarm.control.tick import TickInfo
from dualarm.rotations import Array


@dataclass
class Record:
    """Arrays of a closed-loop run, one row per control tick (pre-step values).

    The task-space vocabulary (:data:`dualarm.core.types.SAMPLE`): ``alpha_p``, ``alpha_w``,
    ``error_p`` (``|e_p|``, m), ``error_w`` (``|eps_e|``), ``angle`` (rad), ``V``.
    ``q`` and ``qdot`` are ``(N, n)`` (rad, rad/s); ``status`` holds DAQP exit flags (1 ok,
    < 0 failed: zero velocity was applied); ``fallbacks`` counts the failures;
    ``n_at_bound`` is the number of joints held at a QP bound per tick. ``q_final`` is the
    configuration after the last tick. ``residual_relative`` / ``residual_absolute`` are the
    task residuals ``|J qdot - v|`` of the relative and absolute tasks (NaN without one) and
    ``n_rows`` the inequality rows of each tick's QP (e.g. collision pairs within detection);
    they are ``None`` in runs stored before they existed. ``p_d`` ``(N, 3)`` and ``q_d``
    ``(N, 4)`` are the goal at each tick when it moves (a reference or a stream; else
    ``None``). ``a_p``, ``a_w``, ``e_p`` and
    ``eps_e`` are read-only aliases (former names).

    Runs with held parts (:mod:`dualarm.robot.parts`, after the tick's physics steps) add:
    ``qpos`` ``(N, nq)`` (every coordinate, the parts' free joints too), ``wrench`` ``(N, 2,
    6)`` (each hand's wrench on its part, N and N m, world, about the tool point),
    ``contact`` ``(N, 3)`` (normal force between the parts and against the world, N; deepest
    penetration, m), ``grasp_error`` ``(N, 2, 2)`` (each grasp's slip, m and rad),
    ``part_pose`` ``(N, k, 7)``, ``internal`` ``(N, 7)`` (a part held by both hands: hand 1's
    internal wrench and the squeeze, N; NaN otherwise), ``insertion`` ``(N, 2)`` (peg: depth
    in the hole and distance from its axis, m; NaN otherwise), ``contact_point`` ``(N, 6)``
    (where the parts touch, m, and the net contact force on the second part, N), ``shift``
    ``(N, 3)`` (the compliant relative task's shift of the relative reference, m, frame 1)
    and ``event``
    (why the run stopped early, e.g. a jam; ``None`` when it ran its whole duration).
    """

    t: Array
    q: Array
    qdot: Array
    alpha_p: Array
    alpha_w: Array
    error_p: Array
    error_w: Array
    angle: Array
    rel_pos: Array
    rel_rot: Array
    V: Array
    c_p: Array
    c_w: Array
    status: Array
    n_at_bound: Array
    q_final: Array
    residual_relative: Array | None = None
    residual_absolute: Array | None = None
    n_rows: Array | None = None
    p_d: Array | None = None
    q_d: Array | None = None
    qpos: Array | None = None
    wrench: Array | None = None
    contact: Array | None = None
    grasp_error: Array | None = None
    part_pose: Array | None = None
    internal: Array | None = None
    insertion: Array | None = None
    contact_point: Array | None = None
    shift: Array | None = None
    event: str | None = None
    fallbacks: int = 0
    rate_hz: float = 0.0
    mode: str = "kinematic"

    @property
    def a_p(self) -> Array:
        """Former name of :attr:`alpha_p`."""
        return self.alpha_p

    @property
    def a_w(self) -> Array:
        """Former name of :attr:`alpha_w`."""
        return self.alpha_w

    @property
    def e_p(self) -> Array:
        """Former name of :attr:`error_p` (``|e_p|``, m)."""
        return self.error_p

    @property
    def eps_e(self) -> Array:
        """Former name of :attr:`error_w` (``|eps_e|``)."""
        return self.error_w

    @classmethod
    def allocate(cls, n_ticks: int, n: int, rate_hz: float, mode: str) -> Record:
        """Zeroed arrays for ``n_ticks`` ticks of ``n`` joints."""
        z = np.zeros
        return cls(
            t=z(n_ticks), q=z((n_ticks, n)), qdot=z((n_ticks, n)), alpha_p=z(n_ticks),
            alpha_w=z(n_ticks), error_p=z(n_ticks), error_w=z(n_ticks), angle=z(n_ticks),
            rel_pos=z(n_ticks), rel_rot=z(n_ticks), V=z(n_ticks), c_p=z(n_ticks),
            c_w=z(n_ticks), status=z(n_ticks, dtype=np.int32),
            n_at_bound=z(n_ticks, dtype=np.int32), q_final=z(n),
            residual_relative=np.full(n_ticks, np.nan), residual_absolute=np.full(n_ticks, np.nan),
            n_rows=z(n_ticks, dtype=np.int32), fallbacks=0, rate_hz=rate_hz, mode=mode,
        )

    def put_goal(self, k: int, info: Any) -> None:
        """Store tick ``k``'s goal from the tick's ``TICK_INFO`` record.

        ``info``: the record (:data:`~dualarm.control.tick_types.TICK_INFO`) or any mapping
        with ``p_d`` and ``q_d``; the goal columns are allocated at the first call.
        """
        if self.p_d is None or self.q_d is None:
            self.p_d = np.full((self.t.shape[0], 3), np.nan)
            self.q_d = np.full((self.t.shape[0], 4), np.nan)
        self.p_d[k] = info["p_d"]
        self.q_d[k] = info["q_d"]

    def allocate_parts(self, nq: int, n_parts: int) -> None:
        """Allocate the held-parts columns (NaN) for :meth:`put_parts`."""
        n = self.t.shape[0]
        self.qpos = np.full((n, nq), np.nan)
        self.wrench = np.full((n, 2, 6), np.nan)
        self.contact = np.full((n, 3), np.nan)
        self.grasp_error = np.full((n, 2, 2), np.nan)
        self.part_pose = np.full((n, n_parts, 7), np.nan)
        self.internal = np.full((n, 7), np.nan)
        self.insertion = np.full((n, 2), np.nan)
        self.contact_point = np.zeros((n, 6))
        self.shift = np.zeros((n, 3))

    def truncate(self, n: int) -> None:
        """Keep the first ``n`` ticks of every per-tick column (a run stopped early)."""
        total = self.t.shape[0]
        for f in fields(self):
            v = getattr(self, f.name)
            if (isinstance(v, np.ndarray) and v.ndim >= 1 and f.name != "q_final"
                    and v.shape[0] == total):
                setattr(self, f.name, v[:n].copy())

    def put(self, k: int, t: float, q: Array, info: TickInfo) -> None:
        """Store tick ``k``."""
        self.t[k] = t
        self.q[k] = q
        self.qdot[k] = info.qdot
        self.alpha_p[k] = info.alpha_p
        self.alpha_w[k] = info.alpha_w
        self.error_p[k] = info.error_p
        self.error_w[k] = info.error_w
        self.angle[k] = info.angle
        self.rel_pos[k] = info.rel_pos
        self.rel_rot[k] = info.rel_rot
        self.V[k] = info.V
        self.c_p[k] = info.c_p
        self.c_w[k] = info.c_w
        self.status[k] = info.status
        self.n_at_bound[k] = info.n_at_bound
        if self.residual_relative is not None:
            self.residual_relative[k] = info.residual_relative
        if self.residual_absolute is not None:
            self.residual_absolute[k] = info.residual_absolute
        if self.n_rows is not None:
            self.n_rows[k] = info.n_rows
        if info.status < 0:
            self.fallbacks += 1

    def as_dict(self) -> dict[str, Any]:
        """All fields as a name -> array dict (scalars as 0-d arrays; absent fields left out)."""
        return {f.name: np.asarray(getattr(self, f.name)) for f in fields(self)
                if getattr(self, f.name) is not None}

    @property
    def held(self) -> bool:
        """Whether the run has held parts' columns."""
        return self.wrench is not None


def save_npz(record: Record, path: str | Path) -> Path:
    """Write ``record`` to a compressed ``.npz`` atomically (temporary file + ``os.replace``)."""
    from dualarm.io import write_npz

    return write_npz(path, record.as_dict())


