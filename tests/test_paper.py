"""The paper's claims, each a test that could fail, on the regenerated experiments."""

import json
import os

import numpy as np
import pytest

from dualarm.experiments import paper
from dualarm.experiments import scenarios as S
from dualarm.metrics import relative_difference


@pytest.fixture(scope="module")
def runs():
    return paper.run_all()


@pytest.fixture(scope="module")
def m(runs):
    return paper.metrics_of(runs)


def test_metrics_json_has_exactly_the_issues_form(tmp_path):
    metrics = paper.run_paper(tmp_path, figures=False)
    data = json.loads((tmp_path / "metrics.json").read_text())
    assert data == json.loads(json.dumps(metrics))
    mkeys = {"settling_time", "iae", "final_error", "alpha_p_min", "alpha_p_max",
             "alpha_p_final"}
    ch = {"settling_time", "iae", "final_error"}
    pkeys = {"position", "orientation", "alpha_p_min", "alpha_p_max", "alpha_p_final",
             "alpha_w_min", "alpha_w_max", "alpha_w_final"}
    assert set(data) == {"one_d", "damping", "planar", "pose"}
    assert set(data["one_d"]) == {"symmetric", "asymmetric", "barrier"}
    assert set(data["damping"]) == {"asymmetric", "barrier"}
    for law in data["damping"].values():
        assert set(law) == {"0.0", "0.1", "0.25", "1.0", "5.0"}
        assert all(set(v) == mkeys for v in law.values())
    assert set(data["planar"]) == {"symmetric", "constant", "asymmetric", "barrier"}
    assert all(set(v) == mkeys for v in data["one_d"].values())
    assert all(set(v) == mkeys for v in data["planar"].values())
    assert set(data["pose"]) == {"symmetric", "constant", "asymmetric", "barrier"}
    for v in data["pose"].values():
        assert set(v) == pkeys and set(v["position"]) == ch and set(v["orientation"]) == ch
    # a never-settling error is null
    assert data["pose"]["constant"]["orientation"]["settling_time"] is None


def test_adaptive_laws_lower_the_absolute_iae(m):
    for group in ("one_d", "planar"):
        sym = m[group]["symmetric"]["iae"]
        assert m[group]["asymmetric"]["iae"] < sym
        assert m[group]["barrier"]["iae"] < sym
    sym = m["pose"]["symmetric"]
    for law in ("asymmetric", "barrier"):
        assert m["pose"][law]["position"]["iae"] < sym["position"]["iae"]
        assert m["pose"][law]["orientation"]["iae"] < sym["orientation"]["iae"]


def test_master_slave_settles_later(m):
    assert m["planar"]["constant"]["settling_time"] > m["planar"]["symmetric"]["settling_time"]
    pose = m["pose"]
    assert pose["constant"]["position"]["iae"] > pose["symmetric"]["position"]["iae"]
    assert pose["constant"]["orientation"]["settling_time"] is None  # not settled by T = 10 s
    settled = pose["symmetric"]["orientation"]["settling_time"]
    assert settled is not None and 0.0 < settled < 10.0


def test_barrier_keeps_alpha_inside_where_law_1_leaves(m, runs):
    assert m["one_d"]["asymmetric"]["alpha_p_min"] < 0.0
    assert m["pose"]["asymmetric"]["alpha_w_max"] > 1.0
    for tr in (runs["one_d"]["barrier"], runs["planar"]["barrier"], runs["pose"]["barrier"],
               *runs["damping"]["barrier"].values()):
        assert np.all(tr.alpha_p > 0.0) and np.all(tr.alpha_p < 1.0)
    a_w = runs["pose"]["barrier"].alpha_w
    assert np.all(a_w > 0.0) and np.all(a_w < 1.0)
    # the numerics note: law 2 drives alpha below 1e-16 in the 1-D case and comes back
    assert m["one_d"]["barrier"]["alpha_p_min"] < 1e-16
    assert abs(m["one_d"]["barrier"]["alpha_p_final"] - 0.5) < 1e-3


def test_k_zero_does_not_return_to_half_and_larger_k_stays_closer(m):
    for law in ("asymmetric", "barrier"):
        d = m["damping"][law]
        assert abs(d["0.0"]["alpha_p_final"] - 0.5) > 0.2
        assert abs(d["0.25"]["alpha_p_final"] - 0.5) < 1e-3
        excursion = [0.5 - d[k]["alpha_p_min"] for k in ("0.0", "0.1", "0.25", "1.0", "5.0")]
        assert all(a >= b for a, b in zip(excursion, excursion[1:], strict=False))
        assert excursion[0] > excursion[-1] + 0.1


def test_planar_asymmetry_changes_only_the_component_along_p_rd(runs):
    along_s, across_s = paper.planar_components(runs["planar"]["symmetric"])
    for law in ("asymmetric", "barrier", "constant"):
        along, across = paper.planar_components(runs["planar"][law])
        np.testing.assert_allclose(across, across_s, atol=1e-9)
        assert np.max(np.abs(along - along_s)) > 1e-2


def test_metrics_are_converged_in_the_step(m):
    half = paper.metrics_of(paper.run_all(dt=paper.DT / 2))

    def leaves(a, b, path=()):
        if isinstance(a, dict):
            for k in a:
                yield from leaves(a[k], b[k], path + (k,))
        else:
            yield path, a, b

    worst = max(relative_difference(a, b) for _, a, b in leaves(m, half)
                if not _is_tiny(a, b))
    assert worst < 1e-3


def _is_tiny(a, b):
    """Final errors ~1e-9 and alpha values at 1e-25 are compared absolutely."""
    return a is not None and b is not None and max(abs(a), abs(b)) < 1e-6 and abs(a - b) < 1e-9


def test_pose_scenario_uses_the_papers_normalised_quaternions():
    pb = S.pose("symmetric")
    np.testing.assert_allclose(np.linalg.norm(pb.q1), 1.0)
    np.testing.assert_allclose(pb.q1, np.array(S.POSE_Q1) / np.linalg.norm(S.POSE_Q1))


def test_a_figure_worker_whose_parent_is_gone_ends_quietly(capfd):
    """An interrupted parent may end before a worker says it is ready: the worker's reply
    then meets a broken pipe, which ends it without a traceback (as end of file does)."""
    import multiprocessing as mp

    parent, child = mp.get_context("fork").Pipe()
    parent.close()
    paper._serve(child)  # returns: no BrokenPipeError
    assert "Traceback" not in capfd.readouterr().err


def _record_sends(pool, record):
    """Call ``record((figure stem, formats))`` for every job the parent sends a worker."""
    for conn in pool.conns:
        def spy(msg, _send=conn.send):
            if msg is not None:
                record((msg[0][0], msg[2]))
            _send(msg)

        conn.send = spy


def test_the_figure_pool_writes_every_file_and_reports_each_figure_once(tmp_path, runs):
    """Two workers; the last (cheapest) figure is drawn as one task per format."""
    pool = paper.figure_pool(2)
    if pool is None:
        pytest.skip("no fork on this platform")
    done: list[int] = []
    sent: list[tuple[str, tuple[str, ...]]] = []
    _record_sends(pool, sent.append)
    try:
        files = paper.make_figures(runs, tmp_path, pool, ("png", "svg"),
                                   lambda stage, n, total: done.append((stage, n, total)))
    finally:
        pool.close()
    stems = [job[0] for job in paper.figure_jobs(runs)]
    assert [p.name for p in files] == sorted(f"{s}.{f}" for s in stems for f in ("png", "svg"))
    assert all(p.stat().st_size > 1000 for p in files)
    assert done == [("figures", n, 5) for n in range(1, 6)]
    assert sent == [(s, ("png", "svg")) for s in stems[:-1]] + [
        (stems[-1], ("png",)), (stems[-1], ("svg",))]
    # the same bytes as drawn in this process, one file at a time
    alone = tmp_path / "alone"
    alone.mkdir()
    paper.make_figures(runs, alone, None, ("png",))
    for s in stems:
        assert (alone / f"{s}.png").read_bytes() == (tmp_path / f"{s}.png").read_bytes()


def test_run_paper_hands_each_groups_figures_to_the_pool_as_the_group_is_done(
        tmp_path, runs, monkeypatch):
    """The figures of the first groups are sent to the workers while the later groups
    integrate; the last (cheapest) as one task per format; the same files as drawn alone."""
    import multiprocessing as mp

    if (os.cpu_count() or 1) < 2 or "fork" not in mp.get_all_start_methods():
        pytest.skip("no figure pool here (one core, or no fork)")
    events: list[tuple[str, str, tuple[str, ...]]] = []
    run = paper.simulate_rk4
    monkeypatch.setattr(paper, "simulate_rk4",
                        lambda p, *a: (events.append(("run", "", ())), run(p, *a))[1])
    make_pool = paper.figure_pool

    def spied_pool(workers=None):  # every job sent to a worker is an event
        pool = make_pool(workers)
        for conn in pool.conns:  # wait until every worker is ready (matplotlib imported)
            assert conn.recv() == (None, None)
            pool.ready.add(conn)
        _record_sends(pool, lambda sent: events.append(("sent", *sent)))
        return pool

    monkeypatch.setattr(paper, "figure_pool", spied_pool)
    metrics = paper.run_paper(tmp_path, formats=("png", "svg"))
    stems = [job[0] for job in paper.figure_jobs(runs)]
    sent = [(name, fmts) for kind, name, fmts in events if kind == "sent"]
    assert sorted(sent) == sorted([(s, ("png", "svg")) for s in stems[:-1]] + [
        (stems[-1], ("png",)), (stems[-1], ("svg",))])
    assert sent[0] == (stems[0], ("png", "svg"))  # the most expensive first
    first = next(k for k, e in enumerate(events) if e[0] == "sent")
    assert any(e[0] == "run" for e in events[first:])  # runs went on after it was sent
    assert list(metrics) == list(S.all_problems())  # metrics.json keeps its order
    assert list(json.loads((tmp_path / "metrics.json").read_text())) == list(metrics)
    assert (tmp_path / "table.md").read_text() == paper.markdown_table(paper.metrics_of(runs))
    alone = tmp_path / "alone"  # the bytes drawn in this process from the same runs
    alone.mkdir()
    paper.make_figures(runs, alone, None, ("png",))
    for s in stems:
        assert (alone / f"{s}.png").read_bytes() == (tmp_path / f"{s}.png").read_bytes()


def test_a_paper_group_without_a_place_in_the_run_order_is_refused_before_any_run(
        monkeypatch):
    problems = S.all_problems()
    monkeypatch.setattr(S, "all_problems", lambda: {**problems, "extra": problems["one_d"]})
    ran = []
    monkeypatch.setattr(paper, "simulate_rk4", lambda *a: ran.append(a))
    with pytest.raises(RuntimeError, match="extra"):
        paper.run_all(progress=lambda *a: ran.append(a))
    assert ran == []


_WORKER = r"""
import os, signal, sys, time, weakref
from dualarm.experiments import paper

paper._worker_signals()


class Part:
    pass


def hit(_):  # a weakref callback (run by the collector; Python prints what it raises)
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(0.05)  # the handler runs here, in the callback
    print("callback done", flush=True)


part = Part()
ref = weakref.ref(part, hit)
del part
print("after the callback", flush=True)
for _ in range(500):  # SIGALRM raises the deferred exit in ordinary code
    time.sleep(0.002)
print("not ended", flush=True)
"""


def test_a_figure_worker_ends_on_sigterm_caught_in_a_weakref_callback():
    """SIGTERM landing in a callback whose exception Python swallows ("Exception ignored")
    still ends a figure worker, at once and with code 143, without a traceback on stderr."""
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-c", _WORKER], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 143, (res.returncode, res.stdout, res.stderr)
    assert res.stderr == ""
    assert "after the callback" in res.stdout and "not ended" not in res.stdout


def _children_of(pid: int) -> list[int]:
    out = []
    for name in os.listdir("/proc"):
        try:
            with open(f"/proc/{name}/status") as f:
                fields = dict(row.split(":", 1) for row in f if ":" in row)
        except OSError:  # not a process, or gone
            continue
        if int(fields.get("PPid", "0")) == pid:
            out.append(int(name))
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as f:
            return not any(row.startswith("State:") and "Z" in row.split()[1] for row in f)
    except OSError:
        return False


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="reads /proc")
def test_terminating_the_figure_pool_ends_the_seed_by_sigterm_and_its_workers(tmp_path, runs):
    """The seed exits through SIGTERM (code 143, not SIGKILL's -9 after 5 s) and ends the
    workers it forked: its handler looks at its own frames only, not multiprocessing's
    fork frames below them, which count as unsafe code in the parent."""
    pool = paper.figure_pool(2)
    if pool is None:
        pytest.skip("no fork on this platform")
    try:
        # served by a worker that said it was ready: the seed says so after forking the
        # other, so both are up, matplotlib imported
        pool.render(paper.figure_jobs(runs)[-1:], str(tmp_path), ("png",))
        kids = _children_of(pool.procs[0].pid)
        assert kids
    finally:
        pool.terminate()
    assert pool.procs[0].exitcode == 143
    assert not any(_alive(k) for k in kids)
