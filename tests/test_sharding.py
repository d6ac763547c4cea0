"""gf.sweep sharded over 4 XLA host devices gives the unsharded results; with the
compilation cache on, a later process runs the stored program without tracing the solver."""

import os
import subprocess
import sys
import textwrap

import numpy as np

import granfric as gf
from granfric import _exported

CHUNK = 7  # as in test_sweep (one compiled shape); small chunks keep XLA:CPU's all-reduce cheap

_SCRIPT = textwrap.dedent(
    """
    import sys
    import jax
    import numpy as np
    import granfric as gf
    assert len(jax.devices()) == 4, jax.devices()
    gf.enable_compilation_cache(sys.argv[3])
    if sys.argv[4] == "warm":  # the solver must come from the stored program: no trace
        import granfric._sweep as sweep_module

        def traced(*args, **kwargs):
            raise AssertionError("the sweep traced its solver although a program is stored")

        sweep_module.stick_slip_cycle = traced
    k = np.array([134.7, 1077.0])[:, None]
    V = np.geomspace(1e-6, 2e-2, 100)[None, :]
    c = gf.sweep(gf.FrictionParams.paper(), gf.Apparatus(k=k, M=0.0109, V=V),
                 chunk_size=int(sys.argv[2]), shard=True, progress=False)
    np.savez(sys.argv[1], **{name: np.asarray(getattr(c, name)) for name in c.__dataclass_fields__})
    """
)


def test_sharded_sweep_equals_unsharded_and_a_warm_process_does_not_trace(tmp_path):
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4")
    cache = tmp_path / "cache"
    for run in ("cold", "warm"):
        subprocess.run(
            [sys.executable, "-c", _SCRIPT, str(tmp_path / f"{run}.npz"), str(CHUNK), cache, run],
            env=env,
            check=True,
            timeout=300,
            capture_output=True,
        )
    stored = [p.name for p in _exported.export_entries(cache) if p.name.startswith("sweep-")]
    assert len(stored) == 1, stored
    cold, warm = np.load(tmp_path / "cold.npz"), np.load(tmp_path / "warm.npz")
    for name in cold.files:
        np.testing.assert_array_equal(warm[name], cold[name], err_msg=name)
    k = np.array([134.7, 1077.0])[:, None]
    V = np.geomspace(1e-6, 2e-2, 100)[None, :]
    here = gf.sweep(
        gf.FrictionParams.paper(),
        gf.Apparatus(k=k, M=0.0109, V=V),
        chunk_size=CHUNK,
        shard=False,
        progress=False,
    )
    assert set(np.unique(here.regime_code)) == {0, 1, 2}
    for name in here.__dataclass_fields__:
        np.testing.assert_allclose(
            cold[name], np.asarray(getattr(here, name)), rtol=1e-12, atol=0, err_msg=name
        )
