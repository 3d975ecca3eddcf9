"""One response's RBF model, :class:`RBFSurrogate` (scikit-learn's estimator contract; the search
for its kernel, shape, smoothing and output transform by k-fold cross-validation)."""

from __future__ import annotations

import math
import warnings
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.interpolate import RBFInterpolator
from scipy.linalg import LinAlgError, LinAlgWarning
from scipy.spatial import cKDTree

from ..errors import RlvError
from ..numeric import check_bounds, finite_or_none, r2_score


#: Kernels whose epsilon only rescales the smoothing (scipy's docs): no epsilon search.
SCALE_FREE_KERNELS = ("linear", "thin_plate_spline", "cubic", "quintic")
#: Kernels with a shape parameter that must be tuned.
SHAPE_KERNELS = ("multiquadric", "inverse_multiquadric", "inverse_quadratic", "gaussian")
#: scipy's minimum polynomial degree per kernel (below it the system may be singular).
MIN_DEGREE = {"multiquadric": 0, "linear": 0, "thin_plate_spline": 1, "cubic": 1, "quintic": 2}
OUTPUT_TRANSFORMS = ("standardize", "log")

FILE_FORMAT = "rlv-surrogates"
FILE_VERSION = 1
# Training rows whose predictions are stored in the file and checked after reload.
N_CHECK_POINTS = 8



def _n_monomials(n_features: int, degree: int) -> int:
    return 0 if degree < 0 else math.comb(n_features + degree, degree)


def _as_bounds(bounds: Any, n_features: int) -> np.ndarray:
    try:
        return check_bounds(bounds, n_features)
    except (TypeError, ValueError) as exc:  # the bounds of a DOE's design space: the user's
        raise RlvError(str(exc)) from None


def _pooled_scores(y_true: np.ndarray, y_pred: np.ndarray) -> tuple[float, float]:
    residual = y_true - y_pred
    sse = float(residual @ residual)
    sst = float(np.sum((y_true - y_true.mean()) ** 2))
    return math.sqrt(sse / y_true.size), r2_score(sse, sst)


class RBFSurrogate:
    """A radial-basis-function model of one response, hyperparameters chosen by k-fold CV.

    Parameters
    ----------
    kernel_candidates : kernels to try (scipy names). Scale-free ones (thin_plate_spline,
        cubic, quintic, linear) are tried once per smoothing value; shape-parameter ones
        (multiquadric, gaussian, ...) once per epsilon and smoothing value.
    epsilon_candidates : ``"auto"`` or absolute epsilons on the [0, 1]-scaled inputs. ``"auto"``
        uses ``factor / h`` for each factor in ``epsilon_spacing_factors``, with ``h`` the mean
        nearest-neighbour distance of the scaled training inputs (so the basis width is a few
        point spacings whatever the sample size and dimension).
    epsilon_spacing_factors : the factors of ``"auto"``.
    smoothing_candidates : values of RBFInterpolator's ``smoothing`` (0 = interpolation). The
        targets are standardised first, so the values mean the same for every response.
    degree : polynomial degree for every kernel, or None for scipy's minimum per kernel.
    output_transforms : transforms of y to try: ``"standardize"`` (always) and ``"log"`` (only
        if y > 0 throughout; then y is logged before standardising). Log is tried on the
        ``n_log_candidates`` best standardised candidates rather than the whole grid, to save time.
    n_folds : folds of the cross-validation (shuffled with ``seed``).
    bounds : (n_features, 2) lower/upper pairs for scaling the inputs to [0, 1]; None = the
        training data's min/max.
    screen_samples : None (default) = every candidate is cross-validated on all samples. A
        number n = a two-stage search when there are more than 2 n samples: every candidate is
        first cross-validated on a seeded random subset of n samples ("screen" stage; "auto"
        epsilons use the subset's own spacing, so a candidate keeps its width in point
        spacings), then only the finalists are cross-validated on all samples ("full" stage)
        and the choice is made among those. Screening costs about (n / n_samples)^3 of a full
        pass.
    n_finalists : finalists of the screen stage: the best ``n_finalists`` candidates overall,
        plus the best candidate of each kernel when ``finalist_per_kernel``.
    finalist_per_kernel : see ``n_finalists``.

    Fitted attributes
    -----------------
    kernel_, epsilon_ (None for scale-free kernels), smoothing_, degree_, output_transform_,
    cv_rmse_, cv_r2_ (the chosen candidate's pooled out-of-fold scores, in y's units),
    cv_fold_rmse_ (its per-fold RMSE), cv_predictions_ (its out-of-fold predictions),
    cv_results_ (list of dicts, one per candidate: kernel, epsilon, smoothing,
    output_transform, cv_rmse, cv_r2, error, stage ("full" or "screen"); the chosen one is the
    best "full" row), mean_spacing_, lower_, upper_, n_features_in_,
    n_samples_, interpolator_ (the final RBFInterpolator on all samples).
    """

    def __init__(
        self,
        kernel_candidates: Sequence[str] = ("thin_plate_spline", "cubic", "quintic", "multiquadric", "gaussian"),
        epsilon_candidates: str | Sequence[float] = "auto",
        epsilon_spacing_factors: Sequence[float] = (0.1, 0.25, 0.5),
        smoothing_candidates: Sequence[float] = (0.0, 1e-4, 1e-2),
        degree: int | None = None,
        output_transforms: Sequence[str] = ("standardize", "log"),
        n_log_candidates: int = 3,
        n_folds: int = 5,
        seed: int = 0,
        bounds: Any = None,
        screen_samples: int | None = None,
        n_finalists: int = 3,
        finalist_per_kernel: bool = True,
    ):
        self.kernel_candidates = kernel_candidates
        self.epsilon_candidates = epsilon_candidates
        self.epsilon_spacing_factors = epsilon_spacing_factors
        self.smoothing_candidates = smoothing_candidates
        self.degree = degree
        self.output_transforms = output_transforms
        self.n_log_candidates = n_log_candidates
        self.n_folds = n_folds
        self.seed = seed
        self.bounds = bounds
        self.screen_samples = screen_samples
        self.n_finalists = n_finalists
        self.finalist_per_kernel = finalist_per_kernel

    # --- scikit-learn style parameter access ---

    _PARAM_NAMES = (
        "kernel_candidates", "epsilon_candidates", "epsilon_spacing_factors",
        "smoothing_candidates", "degree", "output_transforms", "n_log_candidates", "n_folds",
        "seed", "bounds", "screen_samples", "n_finalists", "finalist_per_kernel",
    )

    def get_params(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in self._PARAM_NAMES}

    def set_params(self, **params: Any) -> "RBFSurrogate":
        for name, value in params.items():
            if name not in self._PARAM_NAMES:
                raise RlvError(f"RBFSurrogate: unknown parameter {name!r}")
            setattr(self, name, value)
        return self

    def __repr__(self) -> str:
        return f"RBFSurrogate(kernel_candidates={tuple(self.kernel_candidates)!r}, n_folds={self.n_folds})"

    # --- validation ---

    def _check_params(self) -> None:
        known = set(SCALE_FREE_KERNELS) | set(SHAPE_KERNELS)
        kernels = list(self.kernel_candidates)
        if not kernels:
            raise RlvError("kernel_candidates: give at least one kernel")
        if self.degree is not None and (not isinstance(self.degree, (int, np.integer)) or self.degree < -1):
            raise RlvError(f"degree: expected an integer >= -1 or None, got {self.degree!r}")
        for kernel in kernels:
            if kernel not in known:
                raise RlvError(f"kernel_candidates: unknown kernel {kernel!r} (known: {', '.join(sorted(known))})")
            if self.degree is not None and self.degree < MIN_DEGREE.get(kernel, -1):
                raise RlvError(f"degree: {self.degree} is below the minimum {MIN_DEGREE[kernel]} for kernel {kernel!r}")
        if not isinstance(self.epsilon_candidates, str):
            eps = np.asarray(self.epsilon_candidates, dtype=float)
            if eps.ndim != 1 or eps.size == 0 or np.any(~np.isfinite(eps)) or np.any(eps <= 0):
                raise RlvError("epsilon_candidates: expected 'auto' or a list of positive numbers")
        elif self.epsilon_candidates != "auto":
            raise RlvError(f"epsilon_candidates: expected 'auto' or numbers, got {self.epsilon_candidates!r}")
        factors = np.asarray(self.epsilon_spacing_factors, dtype=float)
        if factors.ndim != 1 or factors.size == 0 or np.any(factors <= 0):
            raise RlvError("epsilon_spacing_factors: expected a list of positive numbers")
        smoothings = np.asarray(self.smoothing_candidates, dtype=float)
        if smoothings.ndim != 1 or smoothings.size == 0 or np.any(~np.isfinite(smoothings)) or np.any(smoothings < 0):
            raise RlvError("smoothing_candidates: expected a list of non-negative numbers")
        transforms = list(self.output_transforms)
        if "standardize" not in transforms:
            raise RlvError("output_transforms: must include 'standardize'")
        for transform in transforms:
            if transform not in OUTPUT_TRANSFORMS:
                raise RlvError(f"output_transforms: unknown transform {transform!r} (known: {', '.join(OUTPUT_TRANSFORMS)})")
        if not isinstance(self.n_folds, (int, np.integer)) or self.n_folds < 2:
            raise RlvError(f"n_folds: expected an integer >= 2, got {self.n_folds!r}")
        if self.screen_samples is not None and (
                isinstance(self.screen_samples, bool) or not isinstance(self.screen_samples, (int, np.integer))
                or self.screen_samples < 2 * self.n_folds):
            raise RlvError(f"screen_samples: expected None or an integer >= {2 * self.n_folds}, "
                           f"got {self.screen_samples!r}")
        if isinstance(self.n_finalists, bool) or not isinstance(self.n_finalists, (int, np.integer)) \
                or self.n_finalists < 1:
            raise RlvError(f"n_finalists: expected an integer >= 1, got {self.n_finalists!r}")

    @staticmethod
    def _check_X(X: Any, n_features: int | None = None) -> np.ndarray:
        array = np.asarray(X, dtype=float)
        if array.ndim != 2:
            raise RlvError(f"X: expected a 2-D array (n_samples, n_features), got {array.ndim}-D")
        if n_features is not None and array.shape[1] != n_features:
            raise RlvError(f"X: expected {n_features} input columns, got {array.shape[1]}")
        if not np.all(np.isfinite(array)):
            raise RlvError("X: contains NaN or infinite values")
        return array

    # --- transforms ---

    def _scale(self, X: np.ndarray) -> np.ndarray:
        return (X - self.lower_) / (self.upper_ - self.lower_)

    @staticmethod
    def _forward(y: np.ndarray, transform: str) -> tuple[np.ndarray, float, float]:
        base = np.log(y) if transform == "log" else y
        offset = float(base.mean())
        scale = float(base.std())
        if not scale > 0:
            scale = 1.0  # a constant response: the model is the constant
        return (base - offset) / scale, offset, scale

    @staticmethod
    def _inverse(z: np.ndarray, transform: str, offset: float, scale: float) -> np.ndarray:
        base = z * scale + offset
        return np.exp(base) if transform == "log" else base

    # --- candidate grid ---

    def _degree_for(self, kernel: str) -> int:
        return int(self.degree) if self.degree is not None else MIN_DEGREE.get(kernel, 0)

    def _epsilons(self, spacing: float | None = None) -> list[float]:
        if isinstance(self.epsilon_candidates, str):
            spacing = self.mean_spacing_ if spacing is None else spacing
            return [float(f) / spacing for f in self.epsilon_spacing_factors]
        return [float(e) for e in self.epsilon_candidates]

    def _grid(self, spacing: float | None = None) -> list[dict[str, Any]]:
        """The candidates; ``spacing`` (default: the training data's) sets the "auto" epsilons."""
        grid = []
        for kernel in self.kernel_candidates:
            epsilons = [None] if kernel in SCALE_FREE_KERNELS else self._epsilons(spacing)
            for epsilon in epsilons:
                for smoothing in self.smoothing_candidates:
                    grid.append({"kernel": kernel, "epsilon": epsilon, "smoothing": float(smoothing)})
        return grid

    @staticmethod
    def _mean_spacing(Xs: np.ndarray) -> float:
        distances, _ = cKDTree(Xs).query(Xs, k=2)
        return float(np.mean(distances[:, 1]))

    def _screen(self, Xs: np.ndarray, y: np.ndarray, rng: np.random.Generator
                ) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        """Stage one of the two-stage search: every candidate on a random subset. Returns the
        screen rows and the finalists (as full-data candidates, best first)."""
        subset = np.sort(rng.choice(y.size, size=int(self.screen_samples), replace=False))
        Xsub, ysub = Xs[subset], y[subset]
        folds = np.array_split(rng.permutation(subset.size), self.n_folds)
        screen_grid = self._grid(self._mean_spacing(Xsub))
        full_grid = self._grid()  # same order: entry i is candidate i at the full spacing
        rows = []
        for screen_candidate in screen_grid:
            row = self._cross_validate(Xsub, ysub, folds, screen_candidate, "standardize")
            rows.append({**row, "stage": "screen"})
        order = sorted((i for i, r in enumerate(rows) if r["error"] is None), key=lambda i: rows[i]["cv_rmse"])
        if not order:
            return rows, full_grid  # nothing could be screened: try everything on all samples
        chosen = order[: self.n_finalists]
        if self.finalist_per_kernel:
            for kernel in dict.fromkeys(c["kernel"] for c in full_grid):
                best = next((i for i in order if full_grid[i]["kernel"] == kernel), None)
                if best is not None and best not in chosen:
                    chosen.append(best)
        chosen.sort(key=lambda i: rows[i]["cv_rmse"])
        return rows, [full_grid[i] for i in chosen]

    @staticmethod
    def _make_interpolator(X: np.ndarray, z: np.ndarray, kernel: str, epsilon: float | None,
                           smoothing: float, degree: int) -> RBFInterpolator:
        return RBFInterpolator(X, z, kernel=kernel, epsilon=1.0 if epsilon is None else epsilon,
                               smoothing=smoothing, degree=degree)

    def _cross_validate(self, Xs: np.ndarray, y: np.ndarray, folds: list[np.ndarray],
                        candidate: dict[str, Any], transform: str) -> dict[str, Any]:
        """Pooled out-of-fold scores of one candidate, in y's own units."""
        kernel, epsilon, smoothing = candidate["kernel"], candidate["epsilon"], candidate["smoothing"]
        degree = self._degree_for(kernel)
        row = {**candidate, "output_transform": transform, "cv_rmse": math.inf, "cv_r2": math.nan,
               "error": None}
        smallest_train = Xs.shape[0] - max(len(f) for f in folds)
        if smallest_train <= _n_monomials(Xs.shape[1], degree):
            row["error"] = f"too few samples per fold for a degree-{degree} polynomial"
            return row
        oof = np.empty_like(y)
        fold_rmse = []
        all_rows = np.arange(y.size)
        try:
            for test in folds:
                train = np.setdiff1d(all_rows, test, assume_unique=True)
                z, offset, scale = self._forward(y[train], transform)
                with warnings.catch_warnings():
                    # an ill-conditioned candidate shows up as a bad CV score; no need to warn
                    warnings.simplefilter("ignore", LinAlgWarning)
                    model = self._make_interpolator(Xs[train], z, kernel, epsilon, smoothing, degree)
                    with np.errstate(over="ignore", invalid="ignore"):
                        oof[test] = self._inverse(model(Xs[test]), transform, offset, scale)
                fold_rmse.append(math.sqrt(float(np.mean((oof[test] - y[test]) ** 2))))
        except (LinAlgError, ValueError) as exc:
            row["error"] = f"{type(exc).__name__}: {exc}".splitlines()[0]
            return row
        if not np.all(np.isfinite(oof)):
            row["error"] = "non-finite out-of-fold predictions"
            return row
        row["cv_rmse"], row["cv_r2"] = _pooled_scores(y, oof)
        row["_fold_rmse"] = fold_rmse
        row["_oof"] = oof
        return row

    # --- estimator API ---

    def fit(self, X: Any, y: Any) -> "RBFSurrogate":
        """Choose the hyperparameters by k-fold CV, then fit on all samples. Returns self."""
        self._check_params()
        X = self._check_X(X)
        y = np.asarray(y, dtype=float)
        if y.ndim != 1 or y.shape[0] != X.shape[0]:
            raise RlvError(f"y: expected a 1-D array of {X.shape[0]} values, got shape {y.shape}")
        if not np.all(np.isfinite(y)):
            raise RlvError("y: contains NaN or infinite values (drop failed samples first)")
        n_samples, n_features = X.shape
        if n_samples < 2 * self.n_folds:
            raise RlvError(f"X: {n_samples} samples are too few for {self.n_folds}-fold cross-validation")
        if self.bounds is None:
            lower, upper = X.min(axis=0), X.max(axis=0)
            constant = np.flatnonzero(upper <= lower)
            if constant.size:
                raise RlvError(f"X: input column {constant[0]} is constant; give bounds or drop it")
            self.lower_, self.upper_ = lower, upper
        else:
            bounds = _as_bounds(self.bounds, n_features)
            self.lower_, self.upper_ = bounds[:, 0].copy(), bounds[:, 1].copy()
        self.n_features_in_ = n_features
        self.n_samples_ = n_samples
        Xs = self._scale(X)
        if np.any(np.ptp(Xs, axis=0) == 0):
            column = int(np.flatnonzero(np.ptp(Xs, axis=0) == 0)[0])
            raise RlvError(f"X: input column {column} is constant; a surrogate cannot use it")
        self.mean_spacing_ = self._mean_spacing(Xs)
        if not self.mean_spacing_ > 0:
            raise RlvError("X: all samples coincide")

        rng = np.random.default_rng(self.seed)
        folds = np.array_split(rng.permutation(n_samples), self.n_folds)
        screen_rows: list[dict[str, Any]] = []
        candidates = self._grid()
        if self.screen_samples is not None and n_samples > 2 * self.screen_samples:
            screen_rows, candidates = self._screen(Xs, y, np.random.default_rng([self.seed, 1]))
        rows = [{**self._cross_validate(Xs, y, folds, c, "standardize"), "stage": "full"}
                for c in candidates]
        if "log" in self.output_transforms and np.all(y > 0):
            ranked = sorted((r for r in rows if r["error"] is None), key=lambda r: r["cv_rmse"])
            for best in ranked[: self.n_log_candidates]:
                candidate = {k: best[k] for k in ("kernel", "epsilon", "smoothing")}
                rows.append({**self._cross_validate(Xs, y, folds, candidate, "log"), "stage": "full"})
        usable = [r for r in rows if r["error"] is None]
        if not usable:
            first_error = rows[0]["error"]
            raise RlvError(f"surrogate: no candidate could be fitted ({first_error})")
        chosen = min(usable, key=lambda r: r["cv_rmse"])  # first of equals: grid order

        self.kernel_ = chosen["kernel"]
        self.epsilon_ = chosen["epsilon"]
        self.smoothing_ = chosen["smoothing"]
        self.degree_ = self._degree_for(self.kernel_)
        self.output_transform_ = chosen["output_transform"]
        self.cv_rmse_ = chosen["cv_rmse"]
        self.cv_r2_ = chosen["cv_r2"]
        self.cv_fold_rmse_ = np.asarray(chosen["_fold_rmse"])
        self.cv_predictions_ = chosen["_oof"]
        self.cv_results_ = [{k: v for k, v in r.items() if not k.startswith("_")}
                            for r in rows + screen_rows]
        self._fit_final(Xs, y)
        return self

    def _fit_final(self, Xs: np.ndarray, y: np.ndarray) -> None:
        z, self.y_offset_, self.y_scale_ = self._forward(y, self.output_transform_)
        self._fit_interpolator(Xs, z)

    def _fit_interpolator(self, Xs: np.ndarray, z: np.ndarray) -> None:
        # exactly these arrays are saved, so a reload refits the identical interpolator
        self.X_scaled_ = Xs
        self.y_transformed_ = z
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LinAlgWarning)
            self.interpolator_ = self._make_interpolator(
                Xs, z, self.kernel_, self.epsilon_, self.smoothing_, self.degree_)

    def _check_fitted(self) -> None:
        if not hasattr(self, "interpolator_"):
            raise RlvError("surrogate: not fitted yet (call fit first)")

    def _predict_scaled(self, Xs: np.ndarray) -> np.ndarray:
        with np.errstate(over="ignore"):
            return self._inverse(self.interpolator_(Xs), self.output_transform_, self.y_offset_, self.y_scale_)

    def predict(self, X: Any) -> np.ndarray:
        """Predicted response at each row of X (n_samples, n_features) -> (n_samples,)."""
        self._check_fitted()
        X = self._check_X(X, self.n_features_in_)
        return self._predict_scaled(self._scale(X))

    # --- state for saving (JSON-able metadata + arrays) ---

    def _state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        self._check_fitted()
        params = self.get_params()
        params["bounds"] = None if self.bounds is None else np.asarray(self.bounds, float).tolist()
        params = {k: (list(v) if isinstance(v, tuple) else v) for k, v in params.items()}
        cv_results = [
            {**r, "cv_rmse": finite_or_none(r["cv_rmse"]), "cv_r2": finite_or_none(r["cv_r2"])}
            for r in self.cv_results_
        ]
        meta = {
            "params": params,
            "kernel": self.kernel_,
            "epsilon": self.epsilon_,
            "smoothing": self.smoothing_,
            "degree": self.degree_,
            "output_transform": self.output_transform_,
            "y_offset": self.y_offset_,
            "y_scale": self.y_scale_,
            "lower": self.lower_.tolist(),
            "upper": self.upper_.tolist(),
            "mean_spacing": self.mean_spacing_,
            "n_samples": self.n_samples_,
            "cv_rmse": finite_or_none(self.cv_rmse_),
            "cv_r2": finite_or_none(self.cv_r2_),
            "cv_fold_rmse": self.cv_fold_rmse_.tolist(),
            "cv_results": cv_results,
        }
        n_check = min(N_CHECK_POINTS, self.n_samples_)
        arrays = {
            "X_scaled": self.X_scaled_,
            "y_transformed": self.y_transformed_,
            "cv_predictions": self.cv_predictions_,
            "check_predictions": self._predict_scaled(self.X_scaled_[:n_check]),
        }
        return meta, arrays

    @classmethod
    def _from_state(cls, meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> "RBFSurrogate":
        params = dict(meta["params"])
        model = cls(**params)
        model.kernel_ = meta["kernel"]
        model.epsilon_ = meta["epsilon"]
        model.smoothing_ = float(meta["smoothing"])
        model.degree_ = int(meta["degree"])
        model.output_transform_ = meta["output_transform"]
        model.y_offset_ = float(meta["y_offset"])
        model.y_scale_ = float(meta["y_scale"])
        model.lower_ = np.asarray(meta["lower"], dtype=float)
        model.upper_ = np.asarray(meta["upper"], dtype=float)
        model.mean_spacing_ = float(meta["mean_spacing"])
        model.n_samples_ = int(meta["n_samples"])
        model.n_features_in_ = model.lower_.size
        model.cv_rmse_ = math.inf if meta["cv_rmse"] is None else float(meta["cv_rmse"])
        model.cv_r2_ = math.nan if meta["cv_r2"] is None else float(meta["cv_r2"])
        model.cv_fold_rmse_ = np.asarray(meta["cv_fold_rmse"], dtype=float)
        model.cv_results_ = [
            {**r, "cv_rmse": math.inf if r["cv_rmse"] is None else r["cv_rmse"],
             "cv_r2": math.nan if r["cv_r2"] is None else r["cv_r2"]}
            for r in meta["cv_results"]
        ]
        model.cv_predictions_ = np.asarray(arrays["cv_predictions"], dtype=float)
        model._fit_interpolator(np.asarray(arrays["X_scaled"], dtype=float),
                                np.asarray(arrays["y_transformed"], dtype=float))
        return model
