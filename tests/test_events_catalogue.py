"""The slip-event catalogue against independent synthetic recordings (tests/recordings.py).

The generator shares no code with ``fitting``: its events (onset at the random threshold,
peak, re-stick where the slider stops) are the truth each catalogued event is matched to.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from recordings import synthetic_recording
from reference import reference_cycle, slip_profile

import fitting
from fitting._recordings import _ensemble
from fitting._recordings._catalogue import EVENT_FIELDS, RecordingError
from fitting.cli import main

PAPER = dict(alpha=146.99, b=0.392, F0=0.44, F1=0.22, n=2.0)
FIG2 = dict(k=134.7, M=0.0109, V=113.33e-6)
NOISE = 0.002
NOISY = dict(F1_sd=0.05, noise=NOISE, spike_rate=0.002, spike_size=15 * NOISE)


@pytest.fixture(scope="module")
def noisy():
    rec = synthetic_recording(**PAPER, **FIG2, n_events=40, seed=11, **NOISY)
    return rec, fitting.catalogue_events(rec["t"], rec["F"], **FIG2)


@pytest.fixture(scope="module")
def creeping():
    rec = synthetic_recording(**PAPER, **FIG2, n_events=40, seed=12, creep=0.2, **NOISY)
    return rec, fitting.catalogue_events(rec["t"], rec["F"], **FIG2)


def match(rec, cat):
    """Catalogue index -> true event index: the true slip whose interval holds the
    catalogued peak (a margin of 10 ms before the true onset); -1 if none."""
    on = np.array([e["t_onset"] for e in rec["events"]])
    rs = np.array([e["t_restick"] for e in rec["events"]])
    out = []
    for tp in cat.events["t_peak"]:
        hit = np.flatnonzero((tp >= on - 0.01) & (tp <= rs))
        out.append(int(hit[0]) if hit.size == 1 else -1)
    return np.array(out, int)


def truth(rec, name, idx):
    return np.array([rec["events"][i][name] for i in idx])


def check_found(rec, cat, expected=None):
    m = match(rec, cat)
    n_true = len(rec["events"]) if expected is None else expected
    assert np.all(m >= 0), "spurious event(s)"
    assert len(set(m.tolist())) == m.size, "an event catalogued twice"
    assert m.size >= 0.98 * n_true
    return m


@pytest.mark.parametrize("case", ["noisy", "creeping"])
def test_every_slip_found_once_with_forces_within_the_noise(case, request):
    rec, cat = request.getfixturevalue(case)
    m = check_found(rec, cat)
    assert len(cat) == len(rec["events"]) and cat.n_cut_start == cat.n_cut_end == 0
    assert cat.summary["n_spikes"] > 0
    # forces: within 1.5 noise sd (reached: 0.9 sd without creep, 1.0 sd with c = 0.2)
    for name in ("F_onset", "F_peak", "F_restick"):
        err = cat.events[name] - truth(rec, name, m)
        assert np.max(np.abs(err)) <= 1.5 * NOISE, name
    drop = truth(rec, "F_peak", m) - truth(rec, "F_restick", m)
    assert np.max(np.abs(cat.events["drop"] - drop)) <= 2 * NOISE
    # times: the onset is where the force has left the ramp by 3 sd of the denoised force
    # (a few ms after the true onset of these 35 ms slips); the re-stick is where it is back
    # on the next ramp within that distance, which the trough's flat bottom blurs by
    # ~3 sd / (k V / M g) ~ 16 ms. Reached: onset within 6 ms, re-stick within 14 ms.
    d_on = cat.events["t_onset"] - truth(rec, "t_onset", m)
    d_rs = cat.events["t_restick"] - truth(rec, "t_restick", m)
    assert np.all((d_on > -0.004) & (d_on < 0.010))
    assert np.max(np.abs(d_rs)) < 0.020
    # peak slider velocity, denoised: within 8 % (reached 4.5 %)
    v = truth(rec, "v_peak", m)
    assert np.max(np.abs(cat.events["v_peak"] / v - 1)) < 0.08
    assert set(cat.events["quality"]) == {"ok"}


def test_noise_free_recording_measured_exactly():
    rec = synthetic_recording(**PAPER, **FIG2, n_events=12, F1_sd=0.05, seed=3)
    cat = fitting.catalogue_events(rec["t"], rec["F"], **FIG2)
    m = check_found(rec, cat)
    assert len(cat) == 12
    for name in ("F_onset", "F_peak", "F_restick"):  # reached 2e-4 (the noise floor)
        assert np.max(np.abs(cat.events[name] - truth(rec, name, m))) < 5e-4, name


def test_summary_statistics_and_fields(noisy):
    rec, cat = noisy
    s = cat.summary
    drop = cat.events["drop"]
    assert s["n_events"] == len(cat) == 40
    assert s["drop_mean"] == pytest.approx(drop.mean(), rel=1e-12)
    assert s["drop_cv"] == pytest.approx(drop.std(ddof=1) / drop.mean(), rel=1e-12)
    rec_t = np.diff(cat.events["t_onset"])
    np.testing.assert_allclose(cat.events["recurrence"][:-1], rec_t, rtol=1e-12)
    assert np.isnan(cat.events["recurrence"][-1]) and np.isnan(cat.events["stick_duration"][0])
    stick = cat.events["t_onset"][1:] - cat.events["t_restick"][:-1]
    np.testing.assert_allclose(cat.events["stick_duration"][1:], stick, rtol=1e-12)
    r = np.corrcoef(drop[:-1], rec_t)[0, 1]
    assert s["drop_recurrence_correlation"] == pytest.approx(r, rel=1e-10)
    # and the same as the true events' correlation (measurement errors ~1e-3 against a
    # drop spread of ~0.1 M g and a recurrence spread of ~0.5 s)
    m = match(rec, cat)
    drop_true = truth(rec, "F_peak", m) - truth(rec, "F_restick", m)
    r_true = np.corrcoef(drop_true[:-1], np.diff(truth(rec, "t_onset", m)))[0, 1]
    assert s["drop_recurrence_correlation"] == pytest.approx(r_true, abs=0.02)


def test_events_cut_by_either_end_are_left_out(noisy):
    rec, _ = noisy
    ev = rec["events"]
    t, F = rec["t"], rec["F"]
    mid3 = 0.5 * (ev[3]["t_onset"] + ev[3]["t_restick"])
    mid30 = 0.5 * (ev[30]["t_onset"] + ev[30]["t_restick"])
    keep = (t >= mid3) & (t <= mid30)
    cat = fitting.catalogue_events(t[keep], F[keep], **FIG2)
    assert (cat.n_cut_start, cat.n_cut_end) == (1, 1)
    m = check_found(rec, cat, expected=26)
    assert m.tolist() == list(range(4, 30))
    # cut in the middle of sticks: nothing is cut
    a = 0.5 * (ev[3]["t_restick"] + ev[4]["t_onset"])
    b = 0.5 * (ev[30]["t_restick"] + ev[31]["t_onset"])
    keep = (t >= a) & (t <= b)
    cat = fitting.catalogue_events(t[keep], F[keep], **FIG2)
    assert (cat.n_cut_start, cat.n_cut_end, len(cat)) == (0, 0, 27)


def test_slip_segment_runs_from_onset_to_restick(noisy):
    _, cat = noisy
    seg = cat.slip(5)
    assert seg["tau"][0] == 0.0
    assert seg["tau"][-1] == pytest.approx(cat.events["slip_duration"][5], abs=1e-12)
    assert seg["F_smooth"][0] == cat.events["F_onset"][5]
    assert seg["F_smooth"][-1] == cat.events["F_restick"][5]
    assert seg["v"].max() == cat.events["v_peak"][5]


def test_deflection_series_gives_the_same_catalogue(noisy):
    rec, cat = noisy
    dx = rec["F"] * FIG2["M"] * 9.81 / FIG2["k"]
    cat2 = fitting.catalogue_events(rec["t"], dx, kind="deflection_series", **FIG2)
    assert len(cat2) == len(cat)
    np.testing.assert_allclose(cat2.events["F_onset"], cat.events["F_onset"], rtol=1e-9)
    curve = fitting.Curve(
        file="r.csv", kind="deflection_series", x=rec["t"], y=dx, sigma=None,
        x_unit="s", y_unit="m", **FIG2,
    )  # fmt: skip
    cat3 = fitting.catalogue_events(curve)
    assert cat3.file == "r.csv" and len(cat3) == len(cat)


def test_no_slips_give_an_empty_catalogue_with_a_reason():
    t = np.arange(20000) / 2000.0
    rng = np.random.default_rng(0)
    ramp = 0.3 + 0.01 * t + NOISE * rng.standard_normal(t.size)
    ramp[::997] += 0.05  # spikes only
    cat = fitting.catalogue_events(t, ramp, **FIG2)
    assert len(cat) == 0 and "no complete slip events" in cat.reason
    assert cat.as_json()["summary"]["reason"] == cat.reason
    flat = fitting.catalogue_events(t, np.full(t.size, 0.3), **FIG2)
    assert len(flat) == 0 and flat.reason.startswith("flat signal")


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda t, F: (t, np.where(np.arange(t.size) == 500, np.nan, F)), "non-finite"),
        (lambda t, F: (np.where(np.arange(t.size) == 300, t[299], t), F), "repeated time"),
        (lambda t, F: (np.where(np.arange(t.size) == 300, t[298], t), F), "decreasing time"),
        (lambda t, F: (np.r_[t[:400], t[400:] + 1.0], F), "sampling gap"),
        (lambda t, F: (t, np.where(np.arange(t.size) == 10, 1e300, F)), "absurd"),
        (lambda t, F: (t[:20], F[:20]), "at least 50"),
        (lambda t, F: (t, F[:-1]), "one length"),
    ],
)
def test_bad_recordings_are_refused_with_a_clear_error(change, message):
    t = np.arange(2000) / 2000.0
    F = 0.3 + 0.01 * t
    t2, F2 = change(t, F)
    with pytest.raises(RecordingError, match=message):
        fitting.catalogue_events(t2, F2, **FIG2)


def test_bad_apparatus_and_curve_kind():
    t = np.arange(2000) / 2000.0
    with pytest.raises(RecordingError, match=r"k must be a finite number > 0 \(N/m\), got -1"):
        fitting.catalogue_events(t, 0.3 + t, k=-1, M=0.01, V=1e-4)
    with pytest.raises(RecordingError, match="V .* is needed"):
        fitting.catalogue_events(t, 0.3 + t, k=100.0, M=0.01)
    curve = fitting.Curve(
        file="p.csv", kind="period_vs_V", x=[1e-5, 1e-4, 1e-3], y=[1.0, 0.5, 0.1],
        sigma=None, k=100.0, M=0.01, V=None, x_unit="m/s", y_unit="s",
    )  # fmt: skip
    with pytest.raises(RecordingError, match="force_series or deflection_series"):
        fitting.catalogue_events(curve)


def test_catalogue_needs_no_jax():
    code = (
        "import sys, numpy as np, fitting\n"
        "t = np.arange(3000) / 2000.0\n"
        "fitting.catalogue_events(t, 0.3 + 0.1 * (t % 0.5), k=100.0, M=0.01, V=1e-4)\n"
        "assert 'jax' not in sys.modules, 'jax imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_ensemble_curves_of_the_deterministic_cycle_match_the_reference():
    # F1_sd = 0: every event is the reference limit cycle's slip
    cyc = reference_cycle(**PAPER, **FIG2)
    rec = synthetic_recording(**PAPER, **FIG2, n_events=15, seed=4, noise=NOISE,
                              spike_rate=0.002, spike_size=15 * NOISE)  # fmt: skip
    cat = fitting.catalogue_events(rec["t"], rec["F"], **FIG2)
    period, _, amplitude, _ = _ensemble.cycle_point(cat)
    assert period == pytest.approx(cyc["period"], rel=3e-4)  # reached 3e-5
    assert amplitude == pytest.approx(cyc["amplitude"], rel=0.01)  # reached 0.2 %
    # mean slip velocity against the reference profile, shifted by the catalogue's mean
    # onset delay: within 8 % of v_max (reached 4 %)
    tau, v, v_sd, n = _ensemble.slip_velocity_ensemble(cat)
    assert n == 15 and np.all(v_sd > 0)
    delay = np.mean(cat.events["t_onset"] - np.array([e["t_onset"] for e in rec["events"]]))
    _, v_ref, _ = slip_profile(cyc, np.clip(tau + delay, 0.0, cyc["slip_duration"]))
    assert np.max(np.abs(v - v_ref)) < 0.08 * cyc["v_max"]


def test_friction_velocity_loop_matches_the_reference_friction():
    cyc = reference_cycle(**PAPER, **FIG2)
    rec = synthetic_recording(**PAPER, **FIG2, n_events=6, seed=4)
    cat = fitting.catalogue_events(rec["t"], rec["F"], **FIG2)
    v_mean, F_mean, _, n = _ensemble.friction_velocity_ensemble(cat)
    phase = np.linspace(0.0, 1.0, _ensemble.LOOP_POINTS)
    on_true = np.array([e["t_onset"] for e in rec["events"]])
    F_ref = []
    for i in range(n):
        t = cat.events["t_onset"][i] + phase * cat.events["slip_duration"][i]
        _, _, F = slip_profile(cyc, np.clip(t - on_true[i], 0.0, cyc["slip_duration"]))
        F_ref.append(F / (FIG2["M"] * 9.81))
    err = F_mean - np.mean(F_ref, axis=0)
    # the smoothed acceleration blurs the sudden stop at re-stick: the last 20 % of the slip
    # is off by up to 0.1 M g (docs/events.md); before it within 0.015 (reached 0.007)
    assert np.max(np.abs(err[phase <= 0.8])) < 0.015


# ------------------------------------------------------------------------------- CLI
def write_dataset(directory, recordings):
    directory.mkdir(parents=True, exist_ok=True)
    lines = ['title = "test"', 'reference = "tests/recordings.py"']
    for name, rec, V in recordings:
        np.savetxt(directory / name, np.column_stack([rec["t"], rec["F"]]), delimiter=",",
                   header="t_s,F_over_Mg", comments="", fmt="%.10g")  # fmt: skip
        lines += [
            "[[curves]]",
            f'file = "{name}"',
            'kind = "force_series"',
            'x_unit = "s"',
            'y_unit = "1"',
            f"k = {FIG2['k']}",
            f"M = {FIG2['M']}",
            f"V = {V}",
        ]
    (directory / "dataset.toml").write_text("\n".join(lines) + "\n")
    return directory


@pytest.fixture(scope="module")
def cli_dataset(tmp_path_factory):
    recs = []
    for i, V in enumerate((60e-6, 113.33e-6, 200e-6)):
        app = dict(FIG2, V=V)
        rec = synthetic_recording(**PAPER, **app, n_events=8, seed=20 + i, **NOISY)
        recs.append((f"rec_V{i}.csv", rec, V))
    return write_dataset(tmp_path_factory.mktemp("ds") / "ds", recs)


def run_cli(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_json_contract(cli_dataset, capsys):
    code, out, err = run_cli(["events", str(cli_dataset), "--json", "--quiet"], capsys)
    assert code == 0 and err == ""
    report = json.loads(out)
    assert list(report) == ["curves"]
    assert [c["file"] for c in report["curves"]] == ["rec_V0.csv", "rec_V1.csv", "rec_V2.csv"]
    for c in report["curves"]:
        assert list(c) == ["file", "k", "M", "V", "n_events", "events", "summary"]
        assert c["n_events"] == len(c["events"]) == 8
        assert all(list(e) == list(EVENT_FIELDS) for e in c["events"])
        assert c["summary"]["n_events"] == 8 and c["summary"]["reason"] is None
    code, out, _ = run_cli(
        ["events", str(cli_dataset), "--curve", "rec_V1.csv", "--json", "--quiet"], capsys
    )
    assert code == 0 and [c["file"] for c in json.loads(out)["curves"]] == ["rec_V1.csv"]


def test_cli_out_and_refusal_to_overwrite(cli_dataset, tmp_path, capsys):
    out_dir = tmp_path / "cat"
    one = ["--curve", "rec_V0.csv"]  # two figures per recording: one recording keeps it fast
    code, out, _ = run_cli(
        ["events", str(cli_dataset), *one, "--out", str(out_dir), "--quiet"], capsys
    )
    assert code == 0 and "rec_V0.csv" in out
    names = sorted(p.name for p in out_dir.iterdir())
    assert names == ["rec_V0_events.csv", "rec_V0_histograms.png", "rec_V0_recording.png"]
    rows = (out_dir / "rec_V0_events.csv").read_text().splitlines()
    assert rows[0].split(",") == list(EVENT_FIELDS) and len(rows) == 9
    assert (out_dir / "rec_V0_recording.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code, _, err = run_cli(["events", str(cli_dataset), "--out", str(out_dir)], capsys)
    assert code == 2 and "--force" in err and len(err.strip().splitlines()) == 1
    code, _, _ = run_cli(
        ["events", str(cli_dataset), *one, "--out", str(out_dir), "--force", "--quiet"], capsys
    )
    assert code == 0
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    code, _, err = run_cli(["events", str(cli_dataset), "--out", str(blocker / "sub")], capsys)
    assert code == 2 and "is a file, not a folder" in err and len(err.strip().splitlines()) == 1


def test_cli_to_dataset_is_a_dataset_fit_reads(cli_dataset, tmp_path, capsys):
    target = tmp_path / "ensemble"
    code, _, _ = run_cli(["events", str(cli_dataset), "--to-dataset", str(target), "--quiet"],
                         capsys)  # fmt: skip
    assert code == 0
    ds = fitting.load_dataset(target)
    kinds = sorted({c.kind for c in ds.curves})
    assert kinds == ["amplitude_vs_V", "friction_velocity", "period_vs_V", "slip_velocity"]
    period = ds.of_kind("period_vs_V")[0]
    np.testing.assert_allclose(period.x, [60e-6, 113.33e-6, 200e-6])
    # the mean recurrence of 8 random-threshold slips: near the deterministic period
    # ((F1 + drop) / loading rate; 2.44 s at 113 um/s), slower at lower V
    assert period.y[0] > period.y[1] > period.y[2] > 0
    for c in ds.of_kind("slip_velocity"):
        assert c.sigma > 0 and c.x[0] == 0.0 and c.y.max() > 0
    code, _, err = run_cli(["events", str(cli_dataset), "--to-dataset", str(target)], capsys)
    assert code == 2 and "--force" in err


def test_cli_bad_inputs(cli_dataset, tmp_path, capsys):
    code, _, err = run_cli(["events", str(cli_dataset), "--curve", "nope.csv"], capsys)
    assert code == 2 and "nope.csv" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli(["events", str(tmp_path / "missing")], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    code, _, err = run_cli(["events", str(cli_dataset), "--smooth", "4"], capsys)
    assert code == 2 and "--smooth" in err
    # a flat recording: an empty catalogue with its reason, not an error
    t = np.arange(3000) / 2000.0
    flat = write_dataset(tmp_path / "flat", [("flat.csv", dict(t=t, F=np.full(t.size, 0.3)), 1e-4)])
    code, out, _ = run_cli(["events", str(flat), "--json", "--quiet"], capsys)
    assert code == 0
    curve = json.loads(out)["curves"][0]
    assert curve["n_events"] == 0 and curve["summary"]["reason"].startswith("flat signal")
    # absurd values load (they are finite) but are refused by the catalogue: exit 2
    huge = dict(t=t, F=np.where(np.arange(t.size) == 7, 1e300, 0.3 + 0.01 * t))
    bad = write_dataset(tmp_path / "huge", [("huge.csv", huge, 1e-4)])
    code, _, err = run_cli(["events", str(bad), "--json"], capsys)
    assert code == 2 and "huge.csv" in err and "absurd" in err
    assert len(err.strip().splitlines()) == 1
