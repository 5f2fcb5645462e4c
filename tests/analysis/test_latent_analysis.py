"""Linear probing and latent clusters on synthetic latents with known answers."""

import numpy as np
import pytest

from copskin.analysis.clusters import pca, plot_clusters, silhouette, silhouette_over_time
from copskin.analysis.latents import LatentSet
from copskin.analysis.probe import fit_probe, plot_probe, probe_scores, r2_score, ridge_fit

NAMES = ("ball_x", "ball_y", "ball_vx", "ball_vy")


def _synthetic(n, t, h, noise, informative=True, seed=0):
    """States with unit variance; latents = [state + N(0, noise²), distractors]."""
    rng = np.random.default_rng(seed)
    states = rng.standard_normal((n, t, 4))
    signal = states + noise * rng.standard_normal(states.shape) if informative else rng.standard_normal(states.shape)
    distract = rng.standard_normal((n, t, h - 4))
    # hide the signal in a random basis, the same for every set (one "policy")
    mix = np.linalg.qr(np.random.default_rng(999).standard_normal((h, h)))[0]
    latents = np.concatenate([signal, distract], -1) @ mix
    return LatentSet(latents, states, NAMES, dt=0.05)


def test_probe_recovers_the_expected_r2():
    # the best linear decoder of y from y + e (var 1 each) explains var_y / (var_y + σe²) = 0.5
    train, test = _synthetic(200, 25, 32, noise=1.0, seed=1), _synthetic(100, 25, 32, noise=1.0, seed=2)
    probe = fit_probe(train)
    scores = probe_scores(probe, test)
    for name in NAMES:
        assert scores[name]["r2"] == pytest.approx(0.5, abs=0.04)
        assert scores[name]["rmse"] == pytest.approx(np.sqrt(0.5), abs=0.03)
    # cleaner latents: r² = 1 / (1 + 0.2²) ≈ 0.96
    clean = probe_scores(fit_probe(_synthetic(200, 25, 32, 0.2, seed=3)), _synthetic(100, 25, 32, 0.2, seed=4))
    assert clean["ball_x"]["r2"] == pytest.approx(1 / 1.04, abs=0.02)


def test_probe_on_uninformative_latents_gives_zero_r2():
    train = _synthetic(200, 25, 32, 1.0, informative=False, seed=5)
    test = _synthetic(100, 25, 32, 1.0, informative=False, seed=6)
    scores = probe_scores(fit_probe(train), test)
    for name in NAMES:
        assert abs(scores[name]["r2"]) < 0.03


def _naive_silhouette(x, labels):
    s = []
    for i in range(len(x)):
        d = np.linalg.norm(x - x[i], axis=1)
        same = labels == labels[i]
        a = d[same & (np.arange(len(x)) != i)].mean()
        b = min(d[labels == g].mean() for g in np.unique(labels) if g != labels[i])
        s.append((b - a) / max(a, b))
    return float(np.mean(s))


def test_silhouette_matches_its_definition_and_the_limits():
    rng = np.random.default_rng(0)
    labels = np.repeat([0.05, 0.15, 0.25], 30)
    mixed = rng.standard_normal((90, 8))
    assert silhouette(mixed, labels) == pytest.approx(_naive_silhouette(mixed, labels), abs=1e-12)
    assert abs(silhouette(mixed, labels)) < 0.05
    centres = 20.0 * rng.standard_normal((3, 8))
    separated = centres[np.repeat([0, 1, 2], 30)] + rng.standard_normal((90, 8))
    assert silhouette(separated, labels) > 0.8
    assert silhouette(separated, labels) == pytest.approx(_naive_silhouette(separated, labels), abs=1e-12)
    with pytest.raises(ValueError, match="labels"):
        silhouette(mixed, np.zeros(90))


def test_silhouette_over_time_and_figures(tmp_path):
    rng = np.random.default_rng(1)
    n, t, h = 60, 40, 16
    labels = np.repeat([0.05, 0.15, 0.25], 20)
    # clusters that separate over time: the mass-dependent offset grows linearly
    offsets = (labels[:, None, None] * 40.0) * np.linspace(0, 1, t)[None, :, None] * np.ones(h)
    latents = offsets + rng.standard_normal((n, t, h))
    ds = LatentSet(latents, rng.standard_normal((n, t, 4)), NAMES, 0.05, labels=labels)
    sil = silhouette_over_time(ds)
    assert abs(sil[0]) < 0.1 and sil[-1] > 0.6
    assert np.all(np.diff(sil[::8]) > -0.05)  # grows (up to noise)
    mean, comp, ratio = pca(latents.reshape(-1, h), 2)
    assert comp.shape == (2, h) and ratio[0] > 0.5
    assert plot_clusters(ds, tmp_path / "mass.png").stat().st_size > 10_000
    probe = fit_probe(_synthetic(40, 20, 16, 0.5))
    assert plot_probe(probe, _synthetic(5, 20, 16, 0.5), tmp_path / "probe.png").stat().st_size > 10_000


def test_latent_set_round_trip_and_checks(tmp_path):
    ds = _synthetic(4, 6, 8, 0.1)
    ds.alive[1, 4:] = False
    ds.labels = np.array([0.05, 0.05, 0.15, 0.15])
    back = LatentSet.load(ds.save(tmp_path / "lat.npz"))
    assert np.array_equal(back.latents, ds.latents) and np.array_equal(back.alive, ds.alive)
    assert back.state_names == NAMES and back.dt == 0.05 and np.array_equal(back.labels, ds.labels)
    with pytest.raises(ValueError, match="states"):
        LatentSet(np.zeros((2, 3, 4)), np.zeros((2, 4, 1)), ("a",), 0.05)
    bad = np.zeros((2, 3, 4))
    bad[0, 1, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        LatentSet(bad, np.zeros((2, 3, 1)), ("a",), 0.05)


def test_cross_validation_matches_explicit_splits():
    """The sufficient-statistics CV equals refitting on each explicit split, and the final probe
    is the ridge fit on all standardised training steps; dead steps are left out."""
    ds = _synthetic(12, 15, 10, 0.7, seed=7)
    ds.alive[3, 9:] = False
    ds.alive[8, 2:] = False
    folds = 3
    probe = fit_probe(ds, alphas=(0.1, 10.0, 300.0), folds=folds, seed=5)
    x, y = ds.latents[ds.alive].astype(np.float64), ds.states[ds.alive]
    traj = np.nonzero(ds.alive)[0]
    xs = (x - x.mean(0)) / (x.std(0) + 1e-8)
    order = np.random.default_rng(5).permutation(12)
    fold_of = np.empty(12, int)
    fold_of[order] = np.arange(12) % folds
    f = fold_of[traj]
    for a in (0.1, 10.0, 300.0):
        naive = []
        for k in range(folds):
            w, c = ridge_fit(xs[f != k], y[f != k], a)
            naive.append(r2_score(xs[f == k] @ w + c, y[f == k]).mean())
        assert probe.cv_r2[a] == pytest.approx(np.mean(naive), abs=1e-9)
    assert probe.alpha == max(probe.cv_r2, key=probe.cv_r2.get)
    w, c = ridge_fit(xs, y, probe.alpha)
    np.testing.assert_allclose(probe.weight, w, atol=1e-9)
    np.testing.assert_allclose(probe.bias, c, atol=1e-9)
