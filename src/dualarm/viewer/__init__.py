"""``dualarm view``: an interactive 3-D page of a finished robot run, in the browser.

Modules, one job each: :mod:`~dualarm.viewer.data` (read and check the run folder),
:mod:`~dualarm.viewer.geometry` (the model's visible geoms as triangle meshes),
:mod:`~dualarm.viewer.replay` (forward kinematics of the recorded joints),
:mod:`~dualarm.viewer.plot` (alpha and error plots with a time cursor),
:mod:`~dualarm.viewer.style` (colours: the variants' from :mod:`dualarm.style`),
:mod:`~dualarm.viewer.origin` (only the viewer's own page may connect) and
:mod:`~dualarm.viewer.app` (the viser server and page). Needs the ``view`` extra
(``pip install 'dualarm[view]'``: viser); nothing here is imported by ``import dualarm``,
and ``viser`` only when a viewer starts.
"""

from __future__ import annotations

from dualarm.viewer.data import RunData, RunDataError, ViewerDependencyError, load_run_dir

__all__ = ["RunData", "RunDataError", "ViewerDependencyError", "load_run_dir"]
