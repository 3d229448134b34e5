"""The paper's scenarios (``docs/math.md#experiments``) as :class:`TaskSpaceProblem` objects.

Gains throughout: ``gamma = 100``, ``k = 0.25``, ``Kp = Kw = I``, ``Kr = I``; relative task
``v_rd = p1 - p2`` (points) or ``Kr [p1 - p2; eps_r]`` (frames); ``T = 10 s`` (damping
sweeps ``T = 20 s``).
"""

from __future__ import annotations

from typing import Any

from dualarm.laws import CooperationLaw, constant, law1, law2, law3, law4, symmetric
from dualarm.relative import RelativeFeedback
from dualarm.sim import TaskSpaceProblem

GAMMA = 100.0
K = 0.25
DAMPING_KS: tuple[float, ...] = (0.0, 0.1, 0.25, 1.0, 5.0)


def _laws_p(name: str, k: float = K) -> CooperationLaw:
    return {"symmetric": symmetric(), "constant": constant(1.0),
            "asymmetric": law1(GAMMA, k), "barrier": law2(GAMMA, k)}[name]


def one_d(name: str, k: float = K, duration: float = 10.0) -> TaskSpaceProblem:
    """1-D: ``p1 = 0, p2 = 1, p_d = 3``."""
    return TaskSpaceProblem("points", [0.0], [1.0], [3.0], law_p=_laws_p(name, k),
                            relative=RelativeFeedback(1.0), duration=duration)


def damping(name: str, k: float) -> TaskSpaceProblem:
    """The 1-D case with damping ``k``, T = 20 s (``name``: asymmetric or barrier)."""
    return one_d(name, k, duration=20.0)


def planar(name: str) -> TaskSpaceProblem:
    """Planar: ``p1 = [0, 0], p2 = [1, 0], p_d = [-0.1, 0.1]``."""
    return TaskSpaceProblem("points", [0.0, 0.0], [1.0, 0.0], [-0.1, 0.1],
                            law_p=_laws_p(name), relative=RelativeFeedback(1.0),
                            duration=10.0)


POSE_Q1 = (0.9, 0.261, 0.0, 0.348)
POSE_Q2 = (0.9, -0.195, -0.389, 0.0)
POSE_QD = (0.921, 0.275, 0.0, 0.275)


def pose(name: str) -> TaskSpaceProblem:
    """Dual-arm pose (paper's quaternions, normalised on construction)."""
    laws = {"symmetric": (symmetric(), symmetric()),
            "constant": (constant(1.0), constant(1.0)),
            "asymmetric": (law1(GAMMA, K), law3(GAMMA, K)),
            "barrier": (law2(GAMMA, K), law4(GAMMA, K))}[name]
    return TaskSpaceProblem("frames", [1.0, 0.0, -0.2], [0.0, 0.2, 0.25], [0.0, 0.0, 0.0],
                            law_p=laws[0], law_w=laws[1], relative=RelativeFeedback(1.0),
                            q1=POSE_Q1, q2=POSE_Q2, q_d=POSE_QD, duration=10.0)


def all_problems() -> dict[str, dict[str, Any]]:
    """Every experiment of the paper, keyed as in ``metrics.json``."""
    return {
        "one_d": {n: one_d(n) for n in ("symmetric", "asymmetric", "barrier")},
        "damping": {n: {str(k): damping(n, k) for k in DAMPING_KS}
                    for n in ("asymmetric", "barrier")},
        "planar": {n: planar(n) for n in ("symmetric", "constant", "asymmetric", "barrier")},
        "pose": {n: pose(n) for n in ("symmetric", "constant", "asymmetric", "barrier")},
    }
