"""Traced functions kept on disk (granfric._exported): a warm process neither traces nor
exports, a damaged or stale entry is traced again, and a fit through the serialized model
gives the fit of the plain jitted one. Within one process a loaded program is kept
(``_exported._LOADED``); ``new_process`` clears it where a test stands for a later process,
which reads the entry from disk."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import new_process
from test_fit_recovery import _slip_velocity, _write

import fitting
from granfric import _cache, _exported


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    directory = tmp_path / "cache"
    directory.mkdir()
    monkeypatch.setattr(_cache, "_active_dir", directory)
    return directory


def _counted():
    calls = []

    def fn(x, scale):
        calls.append(1)  # runs once per trace
        return {"y": jnp.sin(x) * scale, "s": jnp.sum(x**2)}

    return fn, calls


ARGS = (jnp.linspace(0.0, 1.0, 5), jnp.asarray(2.0))


def _expected():
    x, scale = ARGS
    return np.sin(np.asarray(x)) * 2.0, float(np.sum(np.asarray(x) ** 2))


def _check(out):
    y, s = _expected()
    np.testing.assert_allclose(np.asarray(out["y"]), y, rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(float(out["s"]), s, rtol=1e-15)


def test_second_load_neither_traces_nor_exports(cache_dir, monkeypatch):
    fn, calls = _counted()
    _check(_exported.exported_jit(fn, ARGS, "key-a", "t")(*ARGS))
    assert len(calls) == 1
    (entry,) = _exported.export_entries(cache_dir)
    assert entry.name.startswith("t-")

    def no_export(*a, **k):
        raise AssertionError("traced again although a good entry is stored")

    monkeypatch.setattr(jax.export, "export", no_export)
    new_process(monkeypatch)
    fn2, calls2 = _counted()
    _check(_exported.exported_jit(fn2, ARGS, "key-a", "t")(*ARGS))
    assert calls2 == []


def test_a_process_keeps_what_it_loaded(cache_dir, monkeypatch):
    """A second call with the same key and inputs returns the same program, without
    reading the entry; inputs of other shapes under that key are traced again."""
    fn, calls = _counted()
    first = _exported.exported_jit(fn, ARGS, "key-a", "t")
    (entry,) = _exported.export_entries(cache_dir)
    entry.unlink()  # not read again
    fn2, calls2 = _counted()
    assert _exported.exported_jit(fn2, ARGS, "key-a", "t") is first and calls2 == []
    other = (jnp.linspace(0.0, 1.0, 7), jnp.asarray(2.0))
    fn3, calls3 = _counted()
    out = _exported.exported_jit(fn3, other, "key-a", "t")(*other)
    assert len(calls3) == 1
    np.testing.assert_allclose(np.asarray(out["y"]), np.sin(np.asarray(other[0])) * 2.0)


def test_another_key_is_another_entry(cache_dir):
    fn, calls = _counted()
    fn2, calls2 = _counted()
    _exported.exported_jit(fn, ARGS, "key-a", "t")
    _exported.exported_jit(fn2, ARGS, "key-b", "t")
    assert len(calls) == len(calls2) == 1
    assert len(_exported.export_entries(cache_dir)) == 2


@pytest.mark.parametrize("damage", ["truncated", "garbage-with-checksum", "other-shapes"])
def test_damaged_or_stale_entry_is_traced_again(cache_dir, damage, monkeypatch):
    fn, calls = _counted()
    _exported.exported_jit(fn, ARGS, "key-a", "t")
    (entry,) = _exported.export_entries(cache_dir)
    name = entry.name.removesuffix("-granfric")
    store = _cache._CheckedFileCache(entry.parent)
    if damage == "truncated":
        entry.write_bytes(entry.read_bytes()[:1000])
    elif damage == "garbage-with-checksum":  # passes the checksum, fails to deserialize
        entry.unlink()
        store.put(name, b"not a serialized export")
    else:  # a well-formed export of other shapes under this key
        other = (jnp.linspace(0.0, 1.0, 7), jnp.asarray(2.0))
        blob = jax.export.export(jax.jit(_counted()[0]))(*other).serialize()
        entry.unlink()
        store.put(name, bytes(blob))
    new_process(monkeypatch)
    fn2, calls2 = _counted()
    _check(_exported.exported_jit(fn2, ARGS, "key-a", "t")(*ARGS))
    assert len(calls2) == 1
    # and the entry written in its place is good: a third load does not trace
    new_process(monkeypatch)
    fn3, calls3 = _counted()
    _check(_exported.exported_jit(fn3, ARGS, "key-a", "t")(*ARGS))
    assert calls3 == []


def test_concurrent_writers_leave_one_good_entry(cache_dir, monkeypatch):
    from concurrent.futures import ThreadPoolExecutor

    fns = [_counted()[0] for _ in range(4)]
    with ThreadPoolExecutor(4) as pool:
        loaded = list(pool.map(lambda fn: _exported.exported_jit(fn, ARGS, "key-c", "t"), fns))
    for fn in loaded:
        _check(fn(*ARGS))
    assert len(_exported.export_entries(cache_dir)) == 1
    assert not list((cache_dir / "exported").glob("*.tmp"))
    new_process(monkeypatch)
    fn, calls = _counted()
    _check(_exported.exported_jit(fn, ARGS, "key-c", "t")(*ARGS))
    assert calls == []


def test_cache_off_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.setattr(_cache, "_active_dir", None)
    fn, calls = _counted()
    _check(_exported.exported_jit(fn, ARGS, "key-a", "t")(*ARGS))
    assert not any(tmp_path.rglob("*-granfric"))


def test_enable_compilation_cache_sets_the_export_directory(tmp_path, monkeypatch):
    previous = _cache.active_cache_dir()
    try:
        monkeypatch.setenv("GRANFRIC_NO_CACHE", "1")
        assert _cache.enable_compilation_cache(tmp_path / "x") is None
        assert _cache.active_cache_dir() == previous  # off: nothing new installed
        monkeypatch.delenv("GRANFRIC_NO_CACHE")
        got = _cache.enable_compilation_cache(tmp_path / "y")
        assert got == (tmp_path / "y").resolve() == _cache.active_cache_dir()
    finally:
        if previous is not None:
            _cache.enable_compilation_cache(previous)


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory):
    path = tmp_path_factory.mktemp("slip-export")
    rng = np.random.default_rng(5)
    tau, v, sigma = _slip_velocity(rng, 134.7, 1e-4, num=40)
    meta = dict(x_unit="s", y_unit="m/s", k=134.7, M=0.0109, V=1e-4, sigma=sigma)
    _write(path, [("slip.csv", "slip_velocity", tau, v, meta)])
    return fitting.load_dataset(path)


def test_fit_through_serialized_model_equals_plain_jit_fit(small_dataset, cache_dir, monkeypatch):
    free = ("alpha", "b", "F1")
    monkeypatch.setattr(_cache, "_active_dir", None)
    plain = fitting.FitProblem(small_dataset, free)
    assert not _exported.export_entries(cache_dir)
    monkeypatch.setattr(_cache, "_active_dir", cache_dir)
    fitting.FitProblem(small_dataset, free)  # traces, exports, stores
    assert len(_exported.export_entries(cache_dir)) == 1

    def no_export(*a, **k):
        raise AssertionError("the stored model was traced again")

    monkeypatch.setattr(jax.export, "export", no_export)
    new_process(monkeypatch)
    loaded = fitting.FitProblem(small_dataset, free)
    monkeypatch.undo()
    a = fitting.fit(small_dataset, free, problem=plain)
    b = fitting.fit(small_dataset, free, problem=loaded)
    # The serialized program is the traced one, compiled by the same XLA: measured
    # bit-identical, so compared exactly (a difference would mean another program ran).
    assert a.converged and b.converged and a.iterations == b.iterations
    assert b.params == a.params and b.stderr == a.stderr and b.loss == a.loss
    r_a, J_a = plain.value_and_jacobian(a.theta)
    r_b, J_b = loaded.value_and_jacobian(a.theta)
    np.testing.assert_array_equal(r_b, r_a)
    np.testing.assert_array_equal(J_b, J_a)
