"""Shared test helpers."""

from __future__ import annotations

import math

import numpy as np


def _as_float_array(x):
    return np.asarray(x, dtype=float)


def assert_close_pairs(pairs, rtol, atol=0.0, *, context=""):
    """Compare named (got, want) pairs; report every failing name in one message.

    Args:
        pairs: dict name -> (got, want); values are scalars or arrays (broadcast together).
        rtol: relative tolerance, a float or a dict name -> float (every name must appear).
        atol: absolute tolerance, a float or a dict name -> float (missing names get 0).
        context: prefix for the failure message (e.g. the parameter case).

    A pair fails when any element has |got - want| > atol + rtol |want|, or when got and
    want are not both finite where want is finite (NaN in both places counts as equal, so a
    regime without a period can be compared too).
    """
    if not pairs:
        raise AssertionError("assert_close_pairs called with no pairs")
    if isinstance(rtol, dict):
        missing = set(pairs) - set(rtol)
        if missing:
            raise AssertionError(f"no rtol given for {sorted(missing)}")
    failures = []
    for name, pair in pairs.items():
        if not (isinstance(pair, tuple) and len(pair) == 2):
            raise AssertionError(f"pair {name!r} is not a (got, want) tuple")
        got, want = (_as_float_array(v) for v in pair)
        r = rtol[name] if isinstance(rtol, dict) else rtol
        a = atol.get(name, 0.0) if isinstance(atol, dict) else atol
        got_b, want_b = np.broadcast_arrays(got, want)
        both_nan = np.isnan(got_b) & np.isnan(want_b)
        err = np.abs(got_b - want_b)
        bad = ~both_nan & ~(err <= a + r * np.abs(want_b))  # NaN err counts as bad
        if np.any(bad):
            i = (
                np.unravel_index(
                    np.argmax(np.where(bad, np.nan_to_num(err, nan=np.inf), -1)), bad.shape
                )
                if bad.ndim
                else ()
            )
            g, w = float(got_b[i]), float(want_b[i])
            rel = abs(g - w) / abs(w) if w != 0 and math.isfinite(w) else math.inf
            where = f" at index {tuple(int(j) for j in i)}" if bad.ndim else ""
            failures.append(
                f"{name}: got {g!r}, want {w!r}{where} (rel err {rel:.3e}, rtol {r:g}, "
                f"atol {a:g}; {int(np.sum(bad))} of {bad.size} elements fail)"
            )
    if failures:
        head = f"{context}: " if context else ""
        raise AssertionError(
            head + f"{len(failures)} of {len(pairs)} pairs differ:\n  " + "\n  ".join(failures)
        )


def assert_early_slip_asymptotics(tau, v, F, *, F1g, alpha, b, M, Fmax):
    """The paper's early-slip laws on a slip sampled at times ``tau`` since onset (SI):
    v ≈ F1 α² t³/(3M) and F ≈ F_max + b v − (3M√F1 α)^(2/3) v^(2/3) (F1 in N), to 3 % over
    the samples and 0.5 % at t = 1.6e-4 s (see the callers for the window and corrections)."""
    tau, v, F = (np.asarray(x, dtype=float) for x in (tau, v, F))
    v_paper = F1g * alpha**2 * tau**3 / (3 * M)
    weakening = Fmax + b * v - F  # = F1g (1 - exp(-(alpha tau)^2)) along the slip
    weakening_paper = (3 * M * math.sqrt(F1g) * alpha) ** (2 / 3) * v ** (2 / 3)
    assert_close_pairs(
        {"v ~ t^3": (v, v_paper), "F weakening ~ v^(2/3)": (weakening, weakening_paper)},
        rtol=0.03,
    )
    mid = np.argmin(np.abs(tau - 1.6e-4))
    assert_close_pairs(
        {
            "v ~ t^3 at 1.6e-4 s": (v[mid], v_paper[mid]),
            "F law at 1.6e-4 s": (weakening[mid], weakening_paper[mid]),
        },
        rtol=0.005,
    )


class _CompileRecorder:
    """Names of the XLA compilations while ``recording`` (JAX's monitoring events; jax keeps
    listeners for the process's life, so one listener is registered and switched on and
    off)."""

    def __init__(self):
        self.recording = False
        self.names = []
        import jax.monitoring

        jax.monitoring.register_event_duration_secs_listener(self._listen)

    def _listen(self, event, duration, **kwargs):
        if self.recording and event == "/jax/core/compile/backend_compile_duration":
            self.names.append(kwargs.get("fun_name", "?"))


_RECORDER = None


def compilations(fn):
    """The names of the XLA compilations that calling ``fn()`` performs (``jit(name)``), and
    its result."""
    global _RECORDER
    if _RECORDER is None:
        _RECORDER = _CompileRecorder()
    start = len(_RECORDER.names)
    _RECORDER.recording = True
    try:
        out = fn()
    finally:
        _RECORDER.recording = False
    return _RECORDER.names[start:], out


def assert_failed_diagnostics_are_warned(summary, messages, names, chains):
    """Every diagnostic of a posterior summary that fails the documented thresholds (R-hat >
    1.01, fewer than 100 effective draws per chain, any divergent draw) is named in one of
    ``messages``, the warnings the sampler emitted."""
    for name in names:
        if summary["rhat"][name] > 1.01:
            assert any(f"R-hat of {name}" in m for m in messages), (name, messages)
        if summary["ess_bulk"][name] < 100 * chains:
            assert any(f"effective draws of {name}" in m for m in messages), (name, messages)
    assert (summary["divergences"] > 0) == any("divergent" in m for m in messages), messages


def first_state_errors(target, scales=(0.0, 0.5, 1.0), seed=1):
    """Largest relative differences, over whitened points z at ``scales`` from the centre,
    between a posterior target's first NUTS state (``target.start_state``, assembled from
    the fit's compiled model) and jax.value_and_grad of its traced ``logdensity``: (in the
    log density, in the gradient relative to its largest component)."""
    import jax
    import jax.numpy as jnp

    sampler = jax.jit(jax.value_and_grad(target.logdensity))
    rng = np.random.default_rng(seed)
    worst_value = worst_grad = 0.0
    for scale in scales:
        z = scale * rng.standard_normal(target.D)
        value, grad = target.start_state(z)
        want_value, want_grad = (np.asarray(a) for a in sampler(jnp.asarray(z)))
        worst_value = max(worst_value, abs(value - want_value) / abs(want_value))
        worst_grad = max(worst_grad, np.abs(grad - want_grad).max() / np.abs(want_grad).max())
    return worst_value, worst_grad


def new_process(monkeypatch):
    """Forget the programs this process has loaded (``granfric._exported._LOADED``), as a
    later process would not have them: it reads the stored entries from disk."""
    import collections

    from granfric import _exported

    monkeypatch.setattr(_exported, "_LOADED", collections.OrderedDict())
