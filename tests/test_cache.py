"""The on-disk compilation cache: where it lives, that it is safe, and that it stores the
large executables (no host callbacks in the compiled solvers)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import diffrax
import jax
import jax.numpy as jnp

import granfric as gf
from granfric import _sweep

ROOT = Path(__file__).resolve().parents[1]
SIMULATE = ["-m", "fitting.cli", "simulate", "--k", "134.7", "--M", "0.0109", "--V", "40e-6"]


def _env(**extra):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("GRANFRIC_", "JAX_"))}
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.update(extra)
    return env


def _python(code, **env):
    proc = subprocess.run(
        [sys.executable, "-c", code], env=_env(**env), capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip().splitlines()


def test_importing_granfric_leaves_jax_cache_settings_alone():
    out = _python(
        "import granfric, jax; c = jax.config;"
        "print(c.jax_compilation_cache_dir); print(c.jax_persistent_cache_min_compile_time_secs)",
        GRANFRIC_CACHE_DIR="/nonexistent/should-not-be-used",
    )
    assert out == ["None", "1.0"]


def test_cache_directory_choice(tmp_path):
    code = """
import os, warnings, jax, granfric, platformdirs
from pathlib import Path
os.environ.pop("GRANFRIC_CACHE_DIR", None)
user = Path(platformdirs.user_cache_dir("granfric"), "jax").resolve()
print(granfric.enable_compilation_cache() == user)
os.environ["GRANFRIC_CACHE_DIR"] = r"{env_dir}"
print(granfric.enable_compilation_cache() == Path(r"{env_dir}").resolve())
print(jax.config.jax_compilation_cache_dir == str(Path(r"{env_dir}").resolve()))
print(granfric.enable_compilation_cache(r"{explicit}") == Path(r"{explicit}").resolve())
print(jax.config.jax_compilation_cache_dir == str(Path(r"{explicit}").resolve()))
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    print(granfric.enable_compilation_cache(r"{blocked}") is None)
print(len(caught) == 1 and "{blocked}" in str(caught[0].message))
os.environ["GRANFRIC_NO_CACHE"] = "1"
print(granfric.enable_compilation_cache(r"{explicit}") is None)
"""
    (tmp_path / "file").write_text("not a directory")
    paths = dict(
        env_dir=tmp_path / "from-env",
        explicit=tmp_path / "explicit",
        blocked=tmp_path / "file" / "sub",
    )
    out = _python(code.format(**paths), HOME=str(tmp_path / "home"))
    assert out == ["True"] * 8
    assert (tmp_path / "from-env").is_dir() and (tmp_path / "explicit").is_dir()


def _simulate_processes(n, cache, **env):
    procs = [
        subprocess.Popen(
            [sys.executable, *SIMULATE, "--json"],
            env=_env(GRANFRIC_CACHE_DIR=str(cache), **env),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(n)
    ]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (_, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
    return [json.loads(out) for out, _ in outs], [err for _, err in outs]


def test_concurrent_processes_and_damaged_or_misplaced_entries_are_harmless(tmp_path):
    cache = tmp_path / "cache"
    (reference,), _ = _simulate_processes(1, tmp_path / "unused", GRANFRIC_NO_CACHE="1")
    assert not (tmp_path / "unused").exists()
    # Two processes compiling into the same empty cache at once.
    results, _ = _simulate_processes(2, cache)
    assert results == [reference, reference]
    entries = sorted(cache.glob("*-granfric"), key=lambda e: e.stat().st_size, reverse=True)
    assert entries[0].name.startswith("jit__cycle_si") and not list(cache.glob("*.tmp"))
    good = {e.name: e.read_bytes() for e in entries}
    # The largest entry holds another well-formed entry (this crashes JAX's own file cache);
    # of the rest, truncate half and overwrite the middle of the others.
    entries[0].write_bytes(good[entries[1].name])
    for i, entry in enumerate(entries[1:]):
        data = good[entry.name]
        mid = len(data) // 2
        entry.write_bytes(data[:mid] if i % 2 else data[:mid] + bytes(64) + data[mid + 64 :])
    (result,), (err,) = _simulate_processes(1, cache)
    assert result == reference
    assert "Traceback" not in err
    # Every damaged entry was dropped and compiled again: the cache is whole once more.
    assert {e.name for e in cache.glob("*-granfric")} == set(good)
    (result,), _ = _simulate_processes(1, cache)
    assert result == reference


def _lowered_text(fn, *args):
    return jax.jit(fn).lower(*args).as_text()


def test_compiled_solvers_and_their_derivatives_have_no_host_callbacks():
    """A host callback keeps an executable out of JAX's persistent cache."""
    params = gf.FrictionParams.paper()
    apps = gf.Apparatus(
        k=jnp.array([134.7, 1077.0]),
        M=jnp.full(2, 0.0109),
        V=jnp.array([40e-6, 1e-4]),
        g=jnp.full(2, 9.81),
    )
    ts = jnp.linspace(0.0, 30.0, 16)

    # First: solvers share inner compiled functions (optimistix's, lineax's), and one traced
    # with the checks switched off would hide a callback of the program traced after it.
    def critical(log_alpha):  # V_c and its reverse-mode derivative, as the tests take them
        p = gf.FrictionParams(
            alpha=jnp.exp(log_alpha), b=params.b, F0=params.F0, F1=params.F1, n=params.n
        )
        return gf.critical_velocity(p, 1077.0, 0.0109)

    text = _lowered_text(jax.value_and_grad(critical), jnp.log(params.alpha))
    assert "callback" not in text

    def model(log_alpha):
        p = gf.FrictionParams(
            alpha=jnp.exp(log_alpha), b=params.b, F0=params.F0, F1=params.F1, n=params.n
        )
        adj = diffrax.ForwardMode()  # as fits use it
        cyc = jax.vmap(lambda a: gf.stick_slip_cycle(p, a, adjoint=adj))(apps)
        traj = jax.vmap(lambda a: gf.simulate_exact(p, a, ts, adjoint=adj))(apps)
        smooth = jax.vmap(lambda a: gf.simulate_smooth(p, a, ts, adjoint=adj))(apps)
        return cyc.period, traj.x, smooth.x

    text = _lowered_text(jax.jacfwd(model), jnp.log(params.alpha))
    assert "callback" not in text
    text = _lowered_text(model, jnp.log(params.alpha))
    assert "callback" not in text

    n = len(jax.devices())
    batch = jax.tree.map(lambda x: jnp.full(2 * n, x), (params, gf.Apparatus.paper_fig2()))
    text = _sweep._compiled_cycle(1e-7, 1e-9, n).lower(*batch).as_text()
    assert "callback" not in text


def test_reverse_mode_derivatives_of_the_exact_solver_have_no_host_callbacks():
    """``jax.grad`` of the event-driven solver with its default adjoint: JAX builds the
    derivative after the call returned, so the checks must be off in it too (``_slip`` in
    granfric/_exact.py, which every exact function solves its slips with: here alone and
    vmapped over events). With one callback (lineax's, in the transposed event-time
    derivative) no ``jax.grad`` of them was ever stored in the persistent cache."""
    app = gf.Apparatus.paper_fig2()

    def total(alpha):
        law = gf.FrictionParams(alpha=alpha, b=0.392, F0=0.44, F1=0.22)
        slips = gf.slips_from_thresholds(law, app, jnp.array([0.2, 0.25]))
        return gf.stick_slip_cycle(law, app).period + slips.drop.sum()

    assert _lowered_text(jax.grad(total), 146.99).count("callback") == 0


def test_checked_file_cache_drops_bad_entries_and_prunes(tmp_path, monkeypatch):
    from granfric import _cache

    cache = _cache._CheckedFileCache(tmp_path)
    cache.put("a", b"x" * 100)
    cache.put("b", b"y" * 100)
    assert cache.get("a") == b"x" * 100 and cache.get("missing") is None
    (tmp_path / "a-granfric").write_bytes((tmp_path / "b-granfric").read_bytes())  # misplaced
    assert cache.get("a") is None and not (tmp_path / "a-granfric").exists()
    assert cache.get("b") == b"y" * 100
    monkeypatch.setattr(_cache, "MAX_CACHE_BYTES", 1000)
    pruned = _cache._CheckedFileCache(tmp_path / "pruned")
    (tmp_path / "pruned").mkdir()
    for i in range(33):  # the 33rd write prunes
        pruned.put(f"k{i}", b"z" * 100)
    entries = list((tmp_path / "pruned").glob("*-granfric"))
    assert sum(e.stat().st_size for e in entries) <= 1000
    assert (tmp_path / "pruned" / "k32-granfric").exists()
