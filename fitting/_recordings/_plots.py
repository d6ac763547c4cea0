"""Figures of a slip-event catalogue: a window of the recording, histograms (PNG bytes)."""

from __future__ import annotations

import io

import numpy as np

from ._catalogue import EventCatalogue

#: Events shown in the window of the recording figure.
WINDOW_EVENTS = 8


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _png(fig) -> bytes:
    plt = _pyplot()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def window_of(cat: EventCatalogue, n_events: int = WINDOW_EVENTS) -> tuple[int, int]:
    """Sample range [lo, hi) around ``n_events`` events in the middle of the recording."""
    n = len(cat)
    N = cat.t.size
    if n == 0:
        return 0, min(N, 4000)
    first = max(0, n // 2 - n_events // 2)
    last = min(n - 1, first + n_events - 1)
    on, rs = cat.index[first, 0], cat.index[last, 3]
    pad = max(int(0.3 * (rs - on) / max(last - first + 1, 1)), 20)
    return max(0, on - pad), min(N, rs + pad)


def plot_recording(cat: EventCatalogue) -> bytes:
    """PNG: a readable window of the recording with onsets, peaks and re-sticks marked,
    and one event enlarged with the slider velocity."""
    plt = _pyplot()
    lo, hi = window_of(cat)
    t, F = cat.t, cat.F
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(10, 7), gridspec_kw=dict(height_ratios=[3, 2]))
    ax.plot(t[lo:hi], F[lo:hi], lw=0.5, color="0.6", label="despiked force")
    ax.plot(t[lo:hi], cat.F_smooth[lo:hi], lw=0.9, color="C0", label="denoised force")
    inside = (cat.index[:, 0] >= lo) & (cat.index[:, 3] < hi) if len(cat) else np.zeros(0, bool)
    ev = cat.events
    marks = (
        ("t_onset", "F_onset", "^", "C2", "onset"),
        ("t_peak", "F_peak", "v", "C3", "peak"),
        ("t_restick", "F_restick", "o", "k", "re-stick"),
    )
    for tk, fk, m, col, lab in marks:
        ax.plot(ev[tk][inside], ev[fk][inside], m, color=col, ms=5, mfc="none", label=lab)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("spring force F / (M g)")
    title = f"{cat.file or 'recording'}: k = {cat.k:g} N/m, V = {cat.V * 1e6:g} um/s, "
    title += f"{len(cat)} events ({int(inside.sum())} shown)"
    if cat.reason:
        title += f"\n{cat.reason}"
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="best", ncol=5)

    if len(cat):
        j = int(np.flatnonzero(inside)[0]) if inside.any() else 0
        on, pk, q, rs = cat.index[j]
        span = max(rs - on, 10)
        a, b = max(0, on - span), min(t.size, rs + span)
        t0 = t[on]
        ax2.plot((t[a:b] - t0) * 1e3, F[a:b], lw=0.5, color="0.6")
        ax2.plot((t[a:b] - t0) * 1e3, cat.F_smooth[a:b], lw=1.0, color="C0")
        for tk, fk, m, col, _ in marks:
            ax2.plot((ev[tk][j] - t0) * 1e3, ev[fk][j], m, color=col, ms=7, mfc="none")
        ax2.set_xlabel(f"time since onset (ms), event {j} at t = {t0:.4g} s")
        ax2.set_ylabel("F / (M g)")
        axv = ax2.twinx()
        axv.plot((t[a:b] - t0) * 1e3, cat.v[a:b] * 1e3, lw=0.8, color="C1")
        axv.set_ylabel("slider velocity v (mm/s)", color="C1")
        axv.tick_params(axis="y", colors="C1")
    else:
        ax2.set_axis_off()
    fig.tight_layout()
    return _png(fig)


def plot_histograms(cat: EventCatalogue) -> bytes:
    """PNG: histograms of the force drop and of the recurrence time (onset to next onset)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    s = cat.summary
    for ax, name, scale, label in (
        (axes[0], "drop", 1.0, "force drop F_peak - F_restick (M g)"),
        (axes[1], "recurrence", 1.0, "recurrence, onset to next onset (s)"),
    ):
        x = cat.events[name] * scale
        x = x[np.isfinite(x)]
        if x.size:
            ax.hist(x, bins=max(5, min(40, int(np.sqrt(x.size)) + 1)), color="C0", alpha=0.8)
        ax.set_xlabel(label)
        ax.set_ylabel("events")
        mean, cv = s.get(f"{name}_mean"), s.get(f"{name}_cv")
        text = f"n = {x.size}"
        if x.size > 1:
            text += f", mean {mean:.3g}, CV {cv:.2f}"
        ax.set_title(text, fontsize=9)
    r = s.get("drop_recurrence_correlation")
    fig.suptitle(
        f"{cat.file or 'recording'}: drop-recurrence correlation "
        + ("n/a" if r is None or not np.isfinite(r) else f"{r:.2f}"),
        fontsize=9,
    )
    fig.tight_layout()
    return _png(fig)
