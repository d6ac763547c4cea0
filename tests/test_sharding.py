"""gf.sweep sharded over 4 XLA host devices gives the unsharded results."""

import os
import subprocess
import sys
import textwrap

import numpy as np

import granfric as gf

CHUNK = 7  # as in test_sweep (one compiled shape); small chunks keep XLA:CPU's all-reduce cheap

_SCRIPT = textwrap.dedent(
    """
    import sys
    import jax
    import numpy as np
    import granfric as gf
    assert len(jax.devices()) == 4, jax.devices()
    k = np.array([134.7, 1077.0])[:, None]
    V = np.geomspace(1e-6, 2e-2, 100)[None, :]
    c = gf.sweep(gf.FrictionParams.paper(), gf.Apparatus(k=k, M=0.0109, V=V),
                 chunk_size=int(sys.argv[2]), shard=True, progress=False)
    np.savez(sys.argv[1], **{name: np.asarray(getattr(c, name)) for name in c.__dataclass_fields__})
    """
)


def test_sharded_sweep_equals_unsharded(tmp_path):
    out = tmp_path / "sharded.npz"
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4")
    subprocess.run(
        [sys.executable, "-c", _SCRIPT, str(out), str(CHUNK)],
        env=env,
        check=True,
        timeout=300,
        capture_output=True,
    )
    k = np.array([134.7, 1077.0])[:, None]
    V = np.geomspace(1e-6, 2e-2, 100)[None, :]
    here = gf.sweep(
        gf.FrictionParams.paper(),
        gf.Apparatus(k=k, M=0.0109, V=V),
        chunk_size=CHUNK,
        shard=False,
        progress=False,
    )
    sharded = np.load(out)
    assert set(np.unique(here.regime_code)) == {0, 1, 2}
    for name in here.__dataclass_fields__:
        np.testing.assert_allclose(
            sharded[name], np.asarray(getattr(here, name)), rtol=1e-12, atol=0, err_msg=name
        )
