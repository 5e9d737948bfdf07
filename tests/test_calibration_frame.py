"""Calibration in the device's own frame: solve in a gauge, then align rigidly to the anchors."""

import itertools

import numpy as np
import pytest

import cablehaptics as ch
from cablehaptics.calibration.alignment import align_result, rigid_basis, rigid_fit
from cablehaptics.errors import ConfigurationError


def _rotation(angles_deg):
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("zyx", angles_deg, degrees=True).as_matrix()


def cube_device(rotation=(30.0, 10.0, -5.0), shift=(0.3, -0.2, 1.0)):
    """An 8-cable box frame whose axes are NOT those of any gauge (rotated, shifted)."""
    corners = np.array(list(itertools.product((0.0, 1.0), repeat=3)))
    anchors = (2.0 * corners - 1.0) * [1.5, 1.0, 1.2] @ _rotation(rotation).T + shift
    attachments = 0.05 * (2.0 * corners - 1.0)
    mech = ch.Mechanism(anchors, attachments)
    lengths = mech.cable_lengths(anchors.mean(axis=0))
    return ch.DeviceSpec(mechanism=mech, initial_lengths=lengths, name="box-8")


def chi2_of(result, truth):
    """Mahalanobis distance of the anchor error under the reported (rank 3m-6) covariance."""
    m = truth.shape[0]
    err = (result.anchors - truth).ravel()
    cov = result.geometry_covariance[: 3 * m, : 3 * m]
    w, v = np.linalg.eigh(cov)
    keep = w > w.max() * 1e-9
    return float(np.sum((v[:, keep].T @ err) ** 2 / w[keep])), int(keep.sum())


def test_rigid_fit_recovers_a_known_motion():
    rng = np.random.default_rng(1)
    p = rng.normal(size=(8, 3))
    rot = _rotation((123.0, -40.0, 77.0))
    q = p @ rot.T + [1.0, -2.0, 3.0]
    r, t = rigid_fit(p, q)
    np.testing.assert_allclose(r, rot, atol=1e-12)
    np.testing.assert_allclose(t, [1.0, -2.0, 3.0], atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    # A mirror image is fitted by a proper rotation only when asked for a reflection.
    mirrored = p * [-1.0, 1.0, 1.0]
    r2, _ = rigid_fit(p, mirrored, allow_reflection=True)
    assert np.linalg.det(r2) == pytest.approx(-1.0)
    assert np.linalg.det(rigid_fit(p, mirrored)[0]) == pytest.approx(1.0)
    with pytest.raises(ConfigurationError, match="not all on one line"):
        rigid_fit(np.outer(np.arange(4.0), [1.0, 2.0, 3.0]), np.zeros((4, 3)))


def test_rigid_basis_spans_exactly_the_length_preserving_motions():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(6, 3))
    g = rigid_basis(a)
    assert np.linalg.matrix_rank(g) == 6
    # Finite differences: every pairwise distance is stationary along each column.
    for k in range(6):
        da = g[:, k].reshape(6, 3)
        for i, j in itertools.combinations(range(6), 2):
            d = a[i] - a[j]
            assert abs(d @ (da[i] - da[j])) < 1e-12


@pytest.mark.parametrize("start", ["visits", "nominal"])
def test_eight_cable_result_comes_back_in_the_device_frame(start):
    spec = cube_device()
    data = ch.synthesize(spec, 40, seed=3, noise_std=2e-4, max_tilt=0.0)
    kw = (
        {"visits": data.visits}
        if start == "visits"
        else {"anchors": spec.mechanism.anchors, "initial_lengths": spec.initial_lengths}
    )
    in_gauge = ch.calibrate(data.measurements, data.attachments, **kw)
    aligned = ch.calibrate(
        data.measurements, data.attachments, frame_anchors=spec.mechanism.anchors, **kw
    )
    # Same minimum, another frame: the residual cannot tell them apart ...
    assert aligned.rms_residual == pytest.approx(in_gauge.rms_residual, rel=1e-6)
    # ... but only the aligned one is where the device file says.
    if start == "visits":
        assert np.abs(in_gauge.anchors - data.anchors).max() > 0.5
    err = aligned.anchors - data.anchors
    assert np.all(np.abs(err) < 4.0 * aligned.anchor_std)
    chi2, dof = chi2_of(aligned, data.anchors)
    assert dof == 3 * spec.n_cables - 6
    assert chi2 < dof + 5.0 * np.sqrt(2.0 * dof)
    np.testing.assert_allclose(aligned.initial_lengths, data.initial_lengths,
                               atol=4.0 * aligned.initial_length_std.max())
    assert aligned.alignment is not None and aligned.fixed_components == ()
    d = aligned.to_dict()
    assert d["frame"] == "reference anchors" and d["alignment"]["rms_misfit"] < 0.01


def test_aligned_std_is_gauge_independent_and_matches_monte_carlo():
    spec = cube_device()
    results = []
    for gauge in (ch.Gauge(), ch.Gauge(origin=5, axis=2, plane=7)):
        data = ch.synthesize(spec, 30, seed=11, noise_std=2e-4, max_tilt=0.0, quantise=False,
                             stretch=False)
        results.append(ch.calibrate(data.measurements, data.attachments, visits=data.visits,
                                    gauge=gauge, noise_std=2e-4,
                                    frame_anchors=spec.mechanism.anchors))
    np.testing.assert_allclose(results[0].anchors, results[1].anchors, atol=1e-7)
    np.testing.assert_allclose(results[0].anchor_std, results[1].anchor_std, rtol=1e-4)
    # Monte Carlo over the noise: the spread of the aligned anchors is the reported std.
    errs = []
    for seed in range(40):
        data = ch.synthesize(spec, 30, seed=100 + seed, noise_std=2e-4, max_tilt=0.0,
                             quantise=False, stretch=False)
        r = ch.calibrate(data.measurements, data.attachments,
                         anchors=spec.mechanism.anchors, initial_lengths=spec.initial_lengths,
                         noise_std=2e-4, frame_anchors=spec.mechanism.anchors,
                         condition_number=False)
        errs.append(r.anchors - data.anchors)
    spread = np.sqrt(np.mean(np.square(errs), axis=0))
    ratio = spread / results[0].anchor_std
    # 40 draws: the RMS ratio of a correct std lies within about +-25 % (poses differ per draw).
    assert 0.7 < np.median(ratio) < 1.3


def test_mirror_image_start_is_put_on_the_reference_side():
    # A device whose anchors, put in the paper's gauge by a proper rotation, lie at x < 0: step 1
    # picks the mirror image; the alignment must still land on the device's side.
    spec = cube_device(rotation=(0.0, 0.0, 0.0), shift=(0.0, 0.0, 0.0))
    flipped = spec.with_geometry(spec.mechanism.anchors * [-1.0, 1.0, 1.0],
                                 spec.initial_lengths)
    for dev in (spec, flipped):
        data = ch.synthesize(dev, 30, seed=4, noise_std=1e-4, max_tilt=0.0)
        r = ch.calibrate(data.measurements, data.attachments, visits=data.visits,
                         frame_anchors=dev.mechanism.anchors)
        assert np.abs(r.anchors - data.anchors).max() < 5e-3


def test_align_result_rejects_wrong_reference_shape():
    spec = cube_device()
    data = ch.synthesize(spec, 20, seed=0, noise_std=1e-4, max_tilt=0.0)
    r = ch.calibrate(data.measurements, data.attachments, visits=data.visits)
    with pytest.raises(ConfigurationError, match="reference anchors"):
        align_result(r, np.zeros((4, 3)), data.attachments)
    with pytest.raises(ConfigurationError, match="frame_anchors"):
        ch.calibrate(data.measurements, data.attachments, visits=data.visits,
                     frame_anchors=np.zeros((3, 3)))


def _write_counts(path, readings, spec, *, time=True, names=None, crlf=False, bom=False):
    """Readings [m] as a logger writes them: integer counts, a time column, own names."""
    per_count = spec.reel.length_per_count
    counts = np.rint(readings / per_count * np.asarray(spec.encoder_signs)).astype(np.int64)
    names = names or [f"d_rho_{i + 1}" for i in range(spec.n_cables)]
    lines = [",".join((["time_s"] if time else []) + names)]
    for j, row in enumerate(counts):
        lines.append(",".join(([f"{0.01 * j:.2f}"] if time else []) + [str(c) for c in row]))
    text = ("\r\n" if crlf else "\n").join(lines) + "\n"
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode())


def test_cli_eight_cable_counts_csv_with_time_column_lands_in_the_device_frame(tmp_path):
    """The issue's acceptance case: default options, counts with a time column."""
    import json

    from cablehaptics.cli.main import main

    truth = cube_device()
    signs = (1, -1, 1, 1, -1, 1, 1, -1)
    spec = ch.DeviceSpec(mechanism=truth.mechanism, initial_lengths=truth.initial_lengths,
                         name="box-8", encoder_signs=signs)
    spec.to_toml(tmp_path / "box8.toml")
    data = ch.synthesize(spec, 40, seed=5, noise_std=1e-4, max_tilt=0.0)
    _write_counts(tmp_path / "m.csv", data.measurements, spec, crlf=True, bom=True)
    _write_counts(tmp_path / "v.csv", data.visits, spec)
    out = tmp_path / "result.json"
    code = main(["calibrate", str(tmp_path / "m.csv"), "--visits", str(tmp_path / "v.csv"),
                 "--device", str(tmp_path / "box8.toml"), "--units", "counts",
                 "--out", str(out), "--write-device", str(tmp_path / "cal.toml"), "--quiet"])
    assert code == 0
    result = json.loads(out.read_text())
    anchors, std = np.array(result["anchors"]), np.array(result["anchor_std"])
    assert result["frame"] == "reference anchors"
    assert np.all(np.abs(anchors - data.anchors) < 4.0 * std)
    assert result["alignment"]["rms_misfit"] < 5e-3
    cal = ch.load_device(tmp_path / "cal.toml")
    assert cal.encoder_signs == signs
    np.testing.assert_allclose(cal.mechanism.anchors, anchors)


def test_cli_counts_read_as_metres_is_an_error_with_the_hint(tmp_path, capsys):
    from cablehaptics.cli.main import main

    spec = cube_device()
    spec.to_toml(tmp_path / "box8.toml")
    data = ch.synthesize(spec, 40, seed=5, noise_std=1e-4, max_tilt=0.0)
    # Counts of a fine encoder, small enough to pass the +-1000 m cell limit as "metres".
    fine = ch.DeviceSpec(mechanism=spec.mechanism, initial_lengths=spec.initial_lengths,
                         reel=ch.ReelSpec(radius=0.005, encoder_counts_per_turn=64))
    _write_counts(tmp_path / "m.csv", data.measurements, fine, time=False)
    _write_counts(tmp_path / "v.csv", data.visits, fine, time=False)
    out = tmp_path / "result.json"
    code = main(["calibrate", str(tmp_path / "m.csv"), "--visits", str(tmp_path / "v.csv"),
                 "--device", str(tmp_path / "box8.toml"), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    assert len(err.strip().splitlines()) == 1 and "are these counts?" in err
