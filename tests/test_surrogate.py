"""RBF surrogates (docs/method.md section 4): recovery of known functions, CV choices, NaN handling,
save/load, accuracy numbers worked out by hand."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.stats import qmc

from rlv_mujoco.errors import RlvError
from rlv_mujoco.figures import plot_predicted_vs_actual
from rlv_mujoco.surrogate import RBFSurrogate, SurrogateSet, accuracy

# deliberately not the unit cube, so the [0, 1] scaling is exercised
BOUNDS = np.array([[-2.0, 3.0], [0.0, 10.0], [1.0, 2.0]])


def unit(X):
    return (X - BOUNDS[:, 0]) / (BOUNDS[:, 1] - BOUNDS[:, 0])


def quadratic_plus_sine(X):
    u = unit(X)
    return u[:, 0] ** 2 + 2.0 * u[:, 1] + np.sin(2.0 * np.pi * u[:, 2])


def lhs(n, seed):
    return qmc.scale(qmc.LatinHypercube(d=3, seed=seed).random(n), BOUNDS[:, 0], BOUNDS[:, 1])


def fresh(n=500, seed=99):
    return qmc.scale(np.random.default_rng(seed).random((n, 3)), BOUNDS[:, 0], BOUNDS[:, 1])


# Best least-squares quadratic in u for f on the uniform cube: it gets u0^2 + 2 u1 exactly, and
# of sin(2 pi u2) only the projection on (u2 - 1/2) (the sine is odd about 1/2, so the constant
# and (u2 - 1/2)^2 parts are 0): coefficient (-1/(2 pi)) / (1/12). Residual mean square
# = 1/2 - 12 / (4 pi^2), so its RMSE is:
QUADRATIC_RMSE = math.sqrt(0.5 - 12.0 / (4.0 * math.pi**2))  # 0.4428
# Var f = Var(u0^2) + Var(2 u1) + Var(sin) = (1/5 - 1/9) + 4/12 + 1/2
F_STD = math.sqrt(1 / 5 - 1 / 9 + 4 / 12 + 1 / 2)  # 0.9603


def test_quadratic_fit_matches_the_reasoned_residual():
    # checks the reasoning behind QUADRATIC_RMSE with numpy's least squares, independently of
    # the surrogate: the bar the RBF has to clear by a wide margin below
    X, Xf = lhs(200, 1), fresh()

    def features(X):
        u = unit(X)
        cols = [np.ones(len(u))] + [u[:, i] for i in range(3)]
        cols += [u[:, i] * u[:, j] for i in range(3) for j in range(i, 3)]
        return np.column_stack(cols)

    coef, *_ = np.linalg.lstsq(features(X), quadratic_plus_sine(X), rcond=None)
    rmse = math.sqrt(np.mean((features(Xf) @ coef - quadratic_plus_sine(Xf)) ** 2))
    assert rmse == pytest.approx(QUADRATIC_RMSE, rel=0.1)


def test_smooth_function_recovered_on_fresh_points():
    X, Xf = lhs(200, 1), fresh()
    model = RBFSurrogate(bounds=BOUNDS).fit(X, quadratic_plus_sine(X))
    scores = accuracy(quadratic_plus_sine(Xf), model.predict(Xf))
    assert scores["n"] == 500
    assert scores["r2"] > 0.99
    # R^2 > 0.99 alone only says RMSE < 0.1 * std f = 0.096; the RBF must capture the sine
    # that a quadratic cannot, i.e. do 100 x better than the best quadratic's 0.443
    assert scores["rmse"] < QUADRATIC_RMSE / 100
    assert scores["rmse"] < 0.1 * F_STD
    # the CV estimate is of the same order as the fresh error (both well under 1 %)
    assert model.cv_r2_ > 0.99
    assert model.cv_rmse_ < QUADRATIC_RMSE / 100


def test_noise_sets_the_floor_of_the_cv_error():
    # y = f + N(0, sigma^2): a held-out noisy value differs from the model by noise plus model
    # error, independent, so CV RMSE^2 ~ sigma^2 + (error vs the truth)^2 >= sigma^2; and a
    # smoothed model is closer to the truth than the noisy data are (error < sigma).
    sigma = 0.05
    X, Xf = lhs(300, 2), fresh()
    y = quadratic_plus_sine(X) + sigma * np.random.default_rng(3).standard_normal(len(X))
    model = RBFSurrogate(bounds=BOUNDS).fit(X, y)
    truth_rmse = accuracy(quadratic_plus_sine(Xf), model.predict(Xf))["rmse"]
    assert truth_rmse < sigma
    assert model.cv_rmse_ > 0.9 * sigma
    assert model.cv_rmse_ == pytest.approx(math.sqrt(sigma**2 + truth_rmse**2), rel=0.25)


def test_cv_rejects_an_absurd_gaussian_epsilon():
    X = lhs(150, 4)
    y = quadratic_plus_sine(X)
    model = RBFSurrogate(bounds=BOUNDS, kernel_candidates=("gaussian", "thin_plate_spline"),
                         epsilon_candidates=(1e3,), smoothing_candidates=(0.0,)).fit(X, y)
    rows = {r["kernel"]: r for r in model.cv_results_}
    assert set(rows) == {"gaussian", "thin_plate_spline"}  # y has negatives: no log rows
    # epsilon 1e3 on [0, 1] inputs: exp(-(1e3 r)^2) vanishes beyond r = 0.01, far below the
    # point spacing, so away from the data the model is its constant term (the fold mean) and
    # the CV error is the spread of y itself: R^2 about 0 (slightly negative), never good
    assert rows["gaussian"]["cv_r2"] < 0.05
    assert rows["gaussian"]["cv_rmse"] == pytest.approx(np.std(y), rel=0.1)
    assert rows["thin_plate_spline"]["cv_r2"] > 0.95
    assert model.kernel_ == "thin_plate_spline"
    assert model.epsilon_ is None
    assert model.cv_rmse_ == rows["thin_plate_spline"]["cv_rmse"]


def test_auto_epsilons_follow_the_point_spacing():
    X = lhs(120, 5)
    model = RBFSurrogate(bounds=BOUNDS, kernel_candidates=("gaussian",), smoothing_candidates=(1e-4,),
                         epsilon_spacing_factors=(0.25, 0.5)).fit(X, quadratic_plus_sine(X))
    # mean nearest-neighbour distance of the scaled points, computed by brute force here
    u = unit(X)
    distances = np.sqrt(((u[:, None, :] - u[None, :, :]) ** 2).sum(-1))
    np.fill_diagonal(distances, np.inf)
    spacing = distances.min(axis=1).mean()
    epsilons = sorted(r["epsilon"] for r in model.cv_results_)
    assert epsilons == pytest.approx([0.25 / spacing, 0.5 / spacing], rel=1e-12)


def test_log_transform_chosen_for_an_exponential_response():
    # log y = 2 u0 + u1 - 1 is linear, which thin-plate splines (with their degree-1 polynomial)
    # reproduce exactly, while y itself is curved
    X = lhs(100, 6)
    u = unit(X)
    y = np.exp(2.0 * u[:, 0] + u[:, 1] - 1.0)
    model = RBFSurrogate(bounds=BOUNDS, kernel_candidates=("thin_plate_spline",),
                         smoothing_candidates=(0.0,)).fit(X, y)
    assert model.output_transform_ == "log"
    by_transform = {r["output_transform"]: r["cv_rmse"] for r in model.cv_results_}
    assert by_transform["log"] < 1e-6 < by_transform["standardize"]
    Xf = fresh(50)
    uf = unit(Xf)
    np.testing.assert_allclose(model.predict(Xf), np.exp(2.0 * uf[:, 0] + uf[:, 1] - 1.0), rtol=1e-6)


def test_input_scaling_defaults_to_the_data_range():
    X = lhs(60, 7)
    model = RBFSurrogate(kernel_candidates=("cubic",), smoothing_candidates=(0.0,)).fit(X, X[:, 0])
    np.testing.assert_array_equal(model.lower_, X.min(axis=0))
    np.testing.assert_array_equal(model.upper_, X.max(axis=0))
    assert model.X_scaled_.min() == 0.0 and model.X_scaled_.max() == 1.0
    # a linear response is inside the cubic kernel's polynomial: reproduced exactly
    Xf = fresh(20)
    np.testing.assert_allclose(model.predict(Xf), Xf[:, 0], atol=1e-9)


def two_responses(n=80, n_failed=7, seed=8):
    X = lhs(n, seed)
    u = unit(X)
    accel = 30.0 + 10.0 * u[:, 0] ** 2 + 5.0 * np.sin(3.0 * u[:, 1]) * u[:, 2]
    clearance = 0.8 - 0.3 * u[:, 1] + 0.1 * u[:, 0] * u[:, 2]
    accel[np.random.default_rng(seed).choice(n, n_failed, replace=False)] = np.nan
    return X, {"a_max": accel, "c_min": clearance}


SMALL = dict(kernel_candidates=("thin_plate_spline", "cubic", "gaussian"),
             epsilon_spacing_factors=(0.25,), smoothing_candidates=(0.0, 1e-3))


def test_nan_rows_are_excluded_and_counted():
    X, responses = two_responses()
    surrogates = SurrogateSet(RBFSurrogate(**SMALL)).fit(X, responses)
    assert surrogates.n_excluded_ == {"a_max": 7, "c_min": 0}
    assert surrogates.n_used_ == {"a_max": 73, "c_min": 80}
    np.testing.assert_array_equal(surrogates.bounds_, np.column_stack([X.min(0), X.max(0)]))
    # the same as a model fitted by hand on the successful rows with the shared bounds
    keep = np.isfinite(responses["a_max"])
    by_hand = RBFSurrogate(**SMALL, bounds=surrogates.bounds_).fit(X[keep], responses["a_max"][keep])
    Xf = fresh(30)
    np.testing.assert_array_equal(surrogates.predict(Xf)["a_max"], by_hand.predict(Xf))
    summary = surrogates.summary()
    assert summary["a_max"]["n_excluded"] == 7 and summary["c_min"]["n_used"] == 80


def test_non_finite_input_rows_are_excluded_for_every_response():
    X, responses = two_responses(n_failed=0)
    X[3, 1] = np.nan
    surrogates = SurrogateSet(RBFSurrogate(**SMALL)).fit(X, responses)
    assert surrogates.n_excluded_ == {"a_max": 1, "c_min": 1}


def test_too_few_successful_samples_raises():
    X, responses = two_responses(n=60, n_failed=45)
    # 3 inputs: minimum max(20, 3 * (3 + 1)) = 20 successful samples; a_max has 15
    with pytest.raises(RlvError, match=r"a_max: only 15 successful samples of 60 \(45 failed\); need at least 20"):
        SurrogateSet(RBFSurrogate(**SMALL)).fit(X, responses)
    # an explicit minimum: c_min with 11 failures leaves 49 < 50
    clearance = np.where(np.arange(60) < 49, responses["c_min"], np.nan)
    with pytest.raises(RlvError, match=r"c_min: only 49 successful samples of 60 \(11 failed\); need at least 50"):
        SurrogateSet(RBFSurrogate(**SMALL), min_samples=50).fit(X, {"c_min": clearance})


def test_save_and_load_give_identical_predictions(tmp_path):
    X, responses = two_responses()
    surrogates = SurrogateSet(RBFSurrogate(**SMALL), input_names=["a_x", "a_y", "b_y"]).fit(X, responses)
    json_path, npz_path = surrogates.save(tmp_path / "surrogates")
    assert json_path.name == "surrogates.json" and npz_path.name == "surrogates.npz"
    # plain JSON and a pickle-free NPZ
    document = json.loads(json_path.read_text())
    assert document["input_names"] == ["a_x", "a_y", "b_y"]
    assert {r["name"] for r in document["responses"]} == {"a_max", "c_min"}
    with np.load(npz_path, allow_pickle=False) as npz:
        assert all(npz[k].dtype == np.float64 for k in npz.files)

    loaded = SurrogateSet.load(tmp_path / "surrogates.json")
    Xf = fresh(200)
    before, after = surrogates.predict(Xf), loaded.predict(Xf)
    assert list(after) == ["a_max", "c_min"]
    for name in before:
        np.testing.assert_array_equal(after[name], before[name])
    assert loaded.summary() == surrogates.summary()
    # and in a fresh process, as `rlv optimize` would load them
    np.save(tmp_path / "Xf.npy", Xf)
    script = (
        "import sys, numpy as np; from rlv_mujoco.surrogate import SurrogateSet; "
        "p = SurrogateSet.load(sys.argv[1]).predict(np.load(sys.argv[2])); "
        "np.savez(sys.argv[3], **p)"
    )
    subprocess.run([sys.executable, "-c", script, str(json_path), str(tmp_path / "Xf.npy"),
                    str(tmp_path / "p.npz")], check=True)
    with np.load(tmp_path / "p.npz") as other_process:
        for name in before:
            np.testing.assert_array_equal(other_process[name], before[name])
    assert loaded.surrogates_["a_max"].cv_results_ == surrogates.surrogates_["a_max"].cv_results_


def test_load_refuses_files_that_do_not_belong_together(tmp_path):
    X, responses = two_responses()
    surrogates = SurrogateSet(RBFSurrogate(**SMALL)).fit(X, responses)
    json_path, npz_path = surrogates.save(tmp_path / "s")
    with np.load(npz_path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays["r0_y_transformed"] = arrays["r0_y_transformed"] + 0.5  # tampered training targets
    np.savez(npz_path, **arrays)
    with pytest.raises(RlvError, match="does not reproduce its saved predictions"):
        SurrogateSet.load(json_path)
    with pytest.raises(RlvError, match="surrogate file not found"):
        SurrogateSet.load(tmp_path / "missing")


def test_bad_input_raises_one_line_errors():
    X = lhs(40, 9)
    y = quadratic_plus_sine(X)
    with pytest.raises(RlvError, match="unknown kernel"):
        RBFSurrogate(kernel_candidates=("sinc",)).fit(X, y)
    with pytest.raises(RlvError, match=r"bounds: expected shape \(3, 2\)"):
        RBFSurrogate(bounds=[[0, 1], [0, 1]]).fit(X, y)
    with pytest.raises(RlvError, match=r"bounds\[1\]: low 1 must be below high 0"):
        RBFSurrogate(bounds=[[0, 1], [1, 0], [0, 1]]).fit(X, y)
    with pytest.raises(RlvError, match="degree: 0 is below the minimum 1"):
        RBFSurrogate(kernel_candidates=("cubic",), degree=0).fit(X, y)
    with pytest.raises(RlvError, match="NaN"):
        RBFSurrogate().fit(X, np.where(np.arange(40) == 3, np.nan, y))
    with pytest.raises(RlvError, match="not fitted"):
        RBFSurrogate().predict(X)
    model = RBFSurrogate(**SMALL).fit(X, y)
    with pytest.raises(RlvError, match="expected 3 input columns, got 2"):
        model.predict(X[:, :2])
    with pytest.raises(RlvError, match="2-D"):
        model.predict(X[0])


def test_accuracy_by_hand():
    # errors 0, 0, 0, 1 -> RMSE sqrt(1/4) = 0.5; SST around mean 2.5 = 2.25 + 0.25 + 0.25 + 2.25 = 5
    # -> R^2 = 1 - 1/5 = 0.8; the NaN pair is left out of all of it
    scores = accuracy([1.0, 2.0, 3.0, 4.0, np.nan], [1.0, 2.0, 3.0, 5.0, 7.0])
    assert scores == {"rmse": pytest.approx(0.5), "r2": pytest.approx(0.8), "max_abs_error": 1.0, "n": 4}
    # predicting the mean everywhere: R^2 = 0; worse than the mean: negative
    assert accuracy([1.0, 3.0], [2.0, 2.0])["r2"] == pytest.approx(0.0)
    assert accuracy([1.0, 3.0], [3.0, 1.0])["r2"] == pytest.approx(-3.0)  # SSE 8, SST 2
    with pytest.raises(RlvError, match="3 true values but 2 predictions"):
        accuracy([1, 2, 3], [1, 2])


def test_predicted_vs_actual_figure(tmp_path):
    actual = {"a_max": np.array([30.0, 35.0, 40.0]), "c_min": np.array([0.6, 0.7, 0.8])}
    predicted = {"a_max": np.array([31.0, 34.0, 40.5]), "c_min": np.array([0.61, 0.69, 0.8])}
    path = plot_predicted_vs_actual(actual, predicted, tmp_path / "fig9.png",
                                    units={"a_max": "m/s^2", "c_min": "m"})
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert (width, height) == (2 * 4.2 * 120, 4.0 * 120)  # two panels side by side at 120 dpi
    with pytest.raises(RlvError, match="no response"):
        plot_predicted_vs_actual({"a": [1.0]}, {"b": [1.0]}, tmp_path / "x.png")


# --- two-stage search and parallel fits (issue 6, speed) ---


def test_screened_search_cross_validates_only_finalists_on_all_samples():
    X, y = lhs(300, 4), quadratic_plus_sine(lhs(300, 4))
    kernels = ("thin_plate_spline", "cubic", "gaussian")
    model = RBFSurrogate(bounds=BOUNDS, kernel_candidates=kernels, smoothing_candidates=(0.0, 1e-3),
                         epsilon_spacing_factors=(0.25, 0.5), screen_samples=100, n_finalists=2,
                         output_transforms=("standardize",)).fit(X, y)
    screen = [r for r in model.cv_results_ if r["stage"] == "screen"]
    full = [r for r in model.cv_results_ if r["stage"] == "full"]
    # grid: 2 scale-free kernels x 2 smoothings + gaussian x 2 epsilons x 2 smoothings = 8
    assert len(screen) == 8
    # finalists: the best 2 of the screen plus the best of any kernel not among them
    ranked = sorted(range(8), key=lambda i: screen[i]["cv_rmse"])
    per_kernel = {next(i for i in ranked if screen[i]["kernel"] == k) for k in kernels}
    finalists = set(ranked[:2]) | per_kernel
    assert len(full) == len(finalists)
    assert sorted(r["kernel"] for r in full) == sorted(screen[i]["kernel"] for i in finalists)
    assert sorted(r["smoothing"] for r in full) == sorted(screen[i]["smoothing"] for i in finalists)
    # the choice is the best full-data row, and its scores are those of that row
    best = min(full, key=lambda r: r["cv_rmse"])
    assert (model.kernel_, model.smoothing_, model.cv_rmse_) == (best["kernel"], best["smoothing"], best["cv_rmse"])
    # a screened gaussian keeps its width in point spacings: eps x full-data spacing is 0.25 or 0.5
    for r in full:
        if r["kernel"] == "gaussian":
            assert r["epsilon"] * model.mean_spacing_ in (pytest.approx(0.25), pytest.approx(0.5))
    # and the screened model recovers the function on fresh points about as well as a full search
    exhaustive = RBFSurrogate(bounds=BOUNDS, kernel_candidates=kernels, smoothing_candidates=(0.0, 1e-3),
                              epsilon_spacing_factors=(0.25, 0.5), output_transforms=("standardize",)).fit(X, y)
    Xf = fresh(300)
    rmse = math.sqrt(np.mean((model.predict(Xf) - quadratic_plus_sine(Xf)) ** 2))
    rmse_full = math.sqrt(np.mean((exhaustive.predict(Xf) - quadratic_plus_sine(Xf)) ** 2))
    assert rmse < 1.2 * rmse_full
    assert rmse < 0.05 * F_STD


def test_screening_is_skipped_for_small_samples_and_bad_settings_are_refused():
    X = lhs(60, 5)
    model = RBFSurrogate(bounds=BOUNDS, kernel_candidates=("cubic",), smoothing_candidates=(0.0,),
                         screen_samples=40).fit(X, quadratic_plus_sine(X))
    assert {r["stage"] for r in model.cv_results_} == {"full"}  # 60 <= 2 x 40: one stage
    with pytest.raises(RlvError, match="screen_samples"):
        RBFSurrogate(screen_samples=3).fit(X, quadratic_plus_sine(X))
    with pytest.raises(RlvError, match="n_finalists"):
        RBFSurrogate(n_finalists=0).fit(X, quadratic_plus_sine(X))


def test_parallel_fit_gives_the_same_models_as_serial(tmp_path):
    X = lhs(80, 6)
    u = unit(X)
    responses = {"a": quadratic_plus_sine(X), "b": np.exp(u[:, 0]), "c": u[:, 1] * u[:, 2]}
    template = RBFSurrogate(kernel_candidates=("thin_plate_spline", "cubic"), smoothing_candidates=(0.0,))
    serial = SurrogateSet(template, n_jobs=1).fit(X, responses)
    parallel = SurrogateSet(template, n_jobs=2, metadata={"source": "test"}).fit(X, responses)
    Xf = fresh(40)
    for name in responses:
        assert parallel.surrogates_[name].kernel_ == serial.surrogates_[name].kernel_
        np.testing.assert_allclose(parallel.predict(Xf)[name], serial.predict(Xf)[name], rtol=1e-10, atol=1e-12)
    parallel.save(tmp_path / "s")
    assert SurrogateSet.load(tmp_path / "s").metadata == {"source": "test"}
