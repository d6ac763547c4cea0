"""gf.sweep: per-point solves, shapes, chunking, flagged bad points, bounded memory."""

import io
import json
import subprocess
import sys
import textwrap

import equinox as eqx
import numpy as np
import pytest

import granfric as gf

P = gf.FrictionParams.paper()
M = 0.0109
# One chunk size for every sweep in the tests (test_cli_sweep and test_plotting too), no
# larger than any batch: the chunk is the compiled shape, and each compile costs seconds.
CHUNK = 7
FIELDS = ("period", "amplitude", "dx_max", "dx_min", "v_max", "slip_duration", "stick_duration")
K = np.array([134.7, 1077.0])
# Stick-slip, oscillatory and steady sliding at both k.
V = np.array([5e-6, 113.33e-6, 1e-3, 5.67e-3, 9e-3, 12.4e-3, 2e-2])


def _grid():
    # The same tolerance as the single calls it is compared with (sweep's default is 1e-7).
    return gf.sweep(
        P,
        gf.Apparatus(k=K[:, None], M=M, V=V[None, :]),
        chunk_size=CHUNK,
        progress=False,
        rtol=1e-8,
        atol=1e-10,
    )


def test_grid_equals_per_point_solves():
    batch = _grid()
    assert batch.period.shape == (K.size, V.size)
    assert set(np.unique(batch.regime_code)) == {0, 1, 2}
    for i, k in enumerate(K):
        for j, v in enumerate(V):
            single = gf.stick_slip_cycle(P, gf.Apparatus(k=k, M=M, V=v), rtol=1e-8, atol=1e-10)
            assert int(batch.regime_code[i, j]) == int(single.regime_code)
            assert int(batch.status[i, j]) == int(single.status) == 0
            # Not bitwise: under vmap a lane's event root-finder iterates on until the
            # slowest lane has converged, which moves a result within the tolerance (~2e-8
            # seen at rtol 1e-8); 1e-7 is ten times the solver tolerance.
            # Durations are compared on the scale of the period (a stick of the oscillatory
            # regime is a small difference of event times).
            period = float(single.period) if np.isfinite(single.period) else 0.0
            for name in FIELDS:
                scale = period if name.endswith(("duration", "period")) else 0.0
                np.testing.assert_allclose(
                    getattr(batch, name)[i, j],
                    float(getattr(single, name)),
                    rtol=1e-7,
                    atol=1e-7 * scale,
                    err_msg=f"{name} at k={k}, V={v}",
                )


def test_point_list_matches_grid_and_scalars_broadcast():
    grid = _grid()
    kk, vv = np.meshgrid(K, V, indexing="ij")
    points = gf.sweep(
        P,
        gf.Apparatus(k=kk.ravel(), M=M, V=vv.ravel()),
        chunk_size=CHUNK,
        progress=False,
        rtol=1e-8,
        atol=1e-10,
    )
    assert points.period.shape == (K.size * V.size,)
    for name in (*FIELDS, "regime_code", "status"):
        np.testing.assert_array_equal(getattr(points, name), getattr(grid, name).ravel())
    # A batch of friction parameters against one apparatus broadcasts too.
    params = gf.FrictionParams(alpha=np.array([100.0, 146.99]), b=0.392, F0=0.44, F1=0.22)
    two = gf.sweep(
        params,
        gf.Apparatus(k=K[0], M=M, V=V[:, None]),
        chunk_size=CHUNK,
        progress=False,
        rtol=1e-8,
        atol=1e-10,
    )
    assert two.period.shape == (V.size, 2)
    np.testing.assert_array_equal(two.period[:, 1], grid.period[0])


def test_a_chunk_size_that_does_not_divide_the_batch_changes_nothing():
    V_many = np.geomspace(1e-6, 2e-2, 40)
    app = gf.Apparatus(k=1077.0, M=M, V=V_many)
    chunked = gf.sweep(P, app, chunk_size=CHUNK, progress=False)  # 16 + 16 + 8 (padded)
    whole = gf.sweep(P, app, chunk_size=40, progress=False)
    for name in (*FIELDS, "regime_code", "status", "dx_steady"):
        np.testing.assert_array_equal(getattr(chunked, name), getattr(whole, name), err_msg=name)


def test_invalid_points_are_flagged_not_fatal():
    app = gf.Apparatus(k=1077.0, M=M, V=V)
    # eqx.tree_at skips the constructor's check, as a traced value would.
    bad_V = V.copy()
    bad_V[[1, 4]] = [-1e-3, np.nan]
    bad = gf.sweep(P, eqx.tree_at(lambda a: a.V, app, bad_V), chunk_size=CHUNK, progress=False)
    good = gf.sweep(P, app, chunk_size=CHUNK, progress=False)
    assert list(np.flatnonzero(bad.status)) == [1, 4]
    assert np.all(bad.status[[1, 4]] == gf.STATUSES.index("invalid-input"))
    assert list(bad.regime[[1, 4]]) == ["invalid-input"] * 2
    assert np.all(np.isnan(bad.period[[1, 4]]))
    keep = np.ones(V.size, bool)
    keep[[1, 4]] = False
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(bad, name)[keep], getattr(good, name)[keep])


class _Terminal(io.StringIO):
    def isatty(self):
        return True


@pytest.mark.parametrize(
    "terminal, enabled, delay, shown",
    [
        (True, True, 0.0, True),  # interactive and past the delay: the bar shows
        (True, True, 60.0, False),  # quick work shows nothing
        (True, False, 0.0, False),  # progress=False / --quiet
        (False, True, 0.0, False),  # non-interactive (logs, pipes): off
    ],
)
def test_progress_bar_goes_to_stderr_only_when_asked_interactive_and_slow(
    monkeypatch, terminal, enabled, delay, shown
):
    from granfric._progress import progress_bar

    err = _Terminal() if terminal else io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    bar = progress_bar(10, "sweep", enabled=enabled, delay=delay)
    bar.update(10)
    bar.close()
    assert ("10/10" in err.getvalue()) == shown, err.getvalue()


_MEMORY_SCRIPT = textwrap.dedent(
    """
    import json, sys, time
    import numpy as np
    import granfric as gf
    n = int(sys.argv[1])
    V = np.geomspace(1e-6, 1e-4, n)  # stick-slip: the cheapest points, memory is the point
    t = time.perf_counter()
    c = gf.sweep(gf.FrictionParams.paper(), gf.Apparatus(k=134.7, M=0.0109, V=V),
                 chunk_size=4096, progress=False)
    # Peak RSS of this process image: VmHWM (ru_maxrss would carry over the high-water
    # mark of the pytest process this one was forked from).
    hwm_kb = next(int(line.split()[1]) for line in open("/proc/self/status")
                  if line.startswith("VmHWM:"))
    print(json.dumps(dict(
        seconds=time.perf_counter() - t, ok=int((c.status == 0).sum()), rss_mb=hwm_kb / 1024)))
    """
)


def test_memory_stays_bounded_in_a_large_sweep():
    # 50,000 points in chunks of 4096 (benchmarks/bench_sweep.py runs 10^6).
    n = 50_000
    run = subprocess.run(
        [sys.executable, "-c", _MEMORY_SCRIPT, str(n)],
        capture_output=True,
        text=True,
        timeout=240,
        check=True,
    )
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["ok"] == n
    assert out["rss_mb"] < 1000, out


@pytest.mark.parametrize("bad", ["shape"])
def test_incompatible_shapes_are_refused(bad):
    with pytest.raises(ValueError):
        gf.sweep(P, gf.Apparatus(k=np.ones(3) * 100, M=M, V=np.ones(4) * 1e-4), progress=False)
