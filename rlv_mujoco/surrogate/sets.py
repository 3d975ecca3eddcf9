"""One model per response (:class:`SurrogateSet`: fitted from a DOE, saved as JSON + NPZ, reloaded
by refitting) and the accuracy of predictions (:func:`accuracy`, Table 9)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import RlvError, damaged_file, read_json
from ..numeric import r2_score

from ..execution import map_batches
from .rbf import FILE_FORMAT, FILE_VERSION, RBFSurrogate, _as_bounds


def _finite_rows(X: np.ndarray) -> np.ndarray:
    return np.all(np.isfinite(X), axis=1)


def _fit_one(params: dict[str, Any], X: np.ndarray, y: np.ndarray) -> "RBFSurrogate":
    """One response's fit."""
    return RBFSurrogate(**params).fit(X, y)


def _fit_job(job: tuple[str, dict, np.ndarray, np.ndarray]) -> "RBFSurrogate":
    """One response's fit in a worker process (top level, so that it pickles)."""
    _, params, X, y = job
    return _fit_one(params, X, y)


def _fit_all(jobs: list[tuple[str, dict, np.ndarray, np.ndarray]], n_jobs: int) -> dict[str, "RBFSurrogate"]:
    """Fit the jobs on ``n_jobs`` worker processes (rlv_mujoco.parallel: BLAS single-threaded
    in each; the processes are the parallelism, threaded BLAS on top would oversubscribe), or
    in this process when one would do."""
    # longest first (cost grows with n^3): the last job to start is a short one
    ordered = sorted(jobs, key=lambda job: -job[2].shape[0])
    fitted = {ordered[index][0]: model
              for index, model in map_batches(_fit_job, ordered, workers=min(n_jobs, len(jobs)))}
    return {name: fitted[name] for name, *_ in jobs}


class SurrogateSet:
    """One :class:`RBFSurrogate` per response, sharing the input scaling.

    Parameters
    ----------
    estimator : the template whose hyperparameters every response's model copies (default:
        ``RBFSurrogate()``). If its ``bounds`` is None, the bounds are the min/max of all finite
        input rows, shared by every response.
    min_samples : the fewest successful samples a response may be fitted from; None =
        ``max(20, 3 * (n_features + 1))``.
    input_names : optional names of the input columns (kept in the saved file).
    n_jobs : processes fitting responses side by side (None or 1: in this process, one after
        the other). The results do not depend on it.
    metadata : optional JSON-able dict kept in the saved file (e.g. where the data came from).

    Fitted attributes
    -----------------
    surrogates_ : dict name -> fitted RBFSurrogate; n_used_ / n_excluded_ : dict name -> the
    number of samples used / excluded (NaN response or non-finite input); bounds_ : (d, 2).
    """

    def __init__(self, estimator: RBFSurrogate | None = None, min_samples: int | None = None,
                 input_names: Sequence[str] | None = None, n_jobs: int | None = None,
                 metadata: Mapping[str, Any] | None = None):
        self.estimator = estimator
        self.min_samples = min_samples
        self.input_names = input_names
        self.n_jobs = n_jobs
        self.metadata = metadata

    def fit(self, X: Any, responses: Mapping[str, Any]) -> "SurrogateSet":
        X = np.asarray(X, dtype=float)
        if X.ndim != 2:
            raise RlvError(f"X: expected a 2-D array (n_samples, n_features), got {X.ndim}-D")
        n_samples, n_features = X.shape
        if self.input_names is not None and len(self.input_names) != n_features:
            raise RlvError(f"input_names: {len(self.input_names)} names for {n_features} input columns")
        if not responses:
            raise RlvError("responses: give at least one response")
        template = self.estimator if self.estimator is not None else RBFSurrogate()
        params = template.get_params()
        good_inputs = _finite_rows(X)
        if params["bounds"] is None:
            if not good_inputs.any():
                raise RlvError("X: no row is finite")
            lower, upper = X[good_inputs].min(axis=0), X[good_inputs].max(axis=0)
            constant = np.flatnonzero(upper <= lower)
            if constant.size:
                raise RlvError(f"X: input column {constant[0]} is constant; give bounds or drop it")
            params["bounds"] = np.column_stack([lower, upper])
        self.bounds_ = _as_bounds(params["bounds"], n_features)
        params["bounds"] = self.bounds_
        minimum = self.min_samples if self.min_samples is not None else max(20, 3 * (n_features + 1))

        if self.n_jobs is not None and (isinstance(self.n_jobs, bool) or not isinstance(self.n_jobs, int)
                                        or self.n_jobs < 1):
            raise RlvError(f"n_jobs: expected None or an integer >= 1, got {self.n_jobs!r}")
        if self.metadata is not None:
            try:
                json.dumps(self.metadata, allow_nan=False)
            except (TypeError, ValueError) as exc:
                raise RlvError(f"metadata: must be JSON-able ({exc})") from None

        self.surrogates_: dict[str, RBFSurrogate] = {}
        self.n_used_: dict[str, int] = {}
        self.n_excluded_: dict[str, int] = {}
        jobs = []
        for name, values in responses.items():
            y = np.asarray(values, dtype=float)
            if y.shape != (n_samples,):
                raise RlvError(f"responses.{name}: expected {n_samples} values, got shape {y.shape}")
            keep = good_inputs & np.isfinite(y)
            n_used = int(keep.sum())
            if n_used < minimum:
                raise RlvError(
                    f"responses.{name}: only {n_used} successful samples of {n_samples} "
                    f"({n_samples - n_used} failed); need at least {minimum}")
            jobs.append((name, params, X[keep], y[keep]))
            self.n_used_[name] = n_used
            self.n_excluded_[name] = n_samples - n_used
        self.surrogates_ = _fit_all(jobs, self.n_jobs or 1)
        self.n_features_in_ = n_features
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "surrogates_"):
            raise RlvError("surrogates: not fitted yet (call fit first)")

    @property
    def response_names(self) -> list[str]:
        self._check_fitted()
        return list(self.surrogates_)

    def predict(self, X: Any) -> dict[str, np.ndarray]:
        """Predictions of every response at the rows of X: dict name -> (n_samples,)."""
        self._check_fitted()
        X = RBFSurrogate._check_X(X, self.n_features_in_)
        return {name: model.predict(X) for name, model in self.surrogates_.items()}

    def summary(self) -> dict[str, dict[str, Any]]:
        """Per response: the chosen hyperparameters, CV scores and sample counts (JSON-able)."""
        self._check_fitted()
        return {
            name: {
                "kernel": m.kernel_, "epsilon": m.epsilon_, "smoothing": m.smoothing_,
                "degree": m.degree_, "output_transform": m.output_transform_,
                "cv_rmse": m.cv_rmse_, "cv_r2": m.cv_r2_,
                "n_used": self.n_used_[name], "n_excluded": self.n_excluded_[name],
            }
            for name, m in self.surrogates_.items()
        }

    # --- files ---

    @staticmethod
    def _paths(path: str | Path) -> tuple[Path, Path]:
        path = Path(path)
        stem = path.with_suffix("") if path.suffix in (".json", ".npz") else path
        return stem.with_name(stem.name + ".json"), stem.with_name(stem.name + ".npz")

    def save(self, path: str | Path) -> tuple[Path, Path]:
        """Write ``<path>.json`` (hyperparameters, scaling, CV tables) and ``<path>.npz``
        (scaled training inputs and transformed targets). Returns the two paths."""
        self._check_fitted()
        json_path, npz_path = self._paths(path)
        json_path.parent.mkdir(parents=True, exist_ok=True)
        responses, arrays = [], {}
        for index, (name, model) in enumerate(self.surrogates_.items()):
            meta, model_arrays = model._state()
            meta.update(name=name, key=f"r{index}", n_used=self.n_used_[name],
                        n_excluded=self.n_excluded_[name])
            responses.append(meta)
            arrays.update({f"r{index}_{k}": v for k, v in model_arrays.items()})
        document = {
            "format": FILE_FORMAT,
            "version": FILE_VERSION,
            "arrays": npz_path.name,
            "n_features": self.n_features_in_,
            "input_names": None if self.input_names is None else list(self.input_names),
            "bounds": self.bounds_.tolist(),
            "min_samples": self.min_samples,
            "metadata": None if self.metadata is None else dict(self.metadata),
            "responses": responses,
        }
        # written beside and renamed: a reader (the optimiser) never sees a half-written file
        npz_tmp = npz_path.with_name(npz_path.stem + ".tmp.npz")
        json_tmp = json_path.with_name(json_path.name + ".tmp")
        np.savez(npz_tmp, **arrays)
        json_tmp.write_text(json.dumps(document, indent=1, allow_nan=False))
        npz_tmp.replace(npz_path)
        json_tmp.replace(json_path)
        return json_path, npz_path

    @classmethod
    def load(cls, path: str | Path) -> "SurrogateSet":
        """Read a saved set and refit its interpolators (deterministic: same predictions)."""
        json_path, npz_path = cls._paths(path)
        for p in (json_path, npz_path):
            if not p.is_file():
                raise RlvError(f"{p}: surrogate file not found")
        document = read_json(json_path, "surrogate file")
        if not isinstance(document, dict) or document.get("format") != FILE_FORMAT:
            raise RlvError(f"{json_path}: not an rlv surrogate file")
        if document.get("version") != FILE_VERSION:
            raise RlvError(f"{json_path}: unsupported surrogate file version {document.get('version')!r}")
        try:
            npz = np.load(npz_path, allow_pickle=False)
        except (OSError, ValueError):  # not an NPZ (np.load takes other bytes for a pickle)
            raise RlvError(f"{npz_path}: not a surrogate array file (.npz)") from None
        try:
            with npz:
                arrays = {k: npz[k] for k in npz.files}
        except (OSError, ValueError, EOFError) as exc:
            raise RlvError(f"{npz_path}: cannot read the surrogate arrays ({exc})") from None
        # a file edited or truncated by hand: a missing key or a wrong type, said in one line
        with damaged_file(json_path, "surrogate file"):
            return cls._from_document(document, arrays, json_path, npz_path)

    @classmethod
    def _from_document(cls, document: dict, arrays: dict, json_path: Path, npz_path: Path) -> "SurrogateSet":
        out = cls(min_samples=document["min_samples"], input_names=document["input_names"],
                  metadata=document.get("metadata"))
        out.n_features_in_ = int(document["n_features"])
        out.bounds_ = np.asarray(document["bounds"], dtype=float)
        out.surrogates_, out.n_used_, out.n_excluded_ = {}, {}, {}
        for meta in document["responses"]:
            name, key = meta["name"], meta["key"]
            try:
                model_arrays = {k: arrays[f"{key}_{k}"] for k in
                                ("X_scaled", "y_transformed", "cv_predictions", "check_predictions")}
            except KeyError as exc:
                raise RlvError(f"{npz_path}: missing array {exc.args[0]} for response {name!r}") from None
            model = RBFSurrogate._from_state(meta, model_arrays)
            stored = model_arrays["check_predictions"]
            again = model._predict_scaled(model.X_scaled_[: stored.size])
            # bit-identical on the same machine and libraries; a different BLAS may differ in the
            # last digits, anything more means the files do not belong together
            if not np.allclose(again, stored, rtol=1e-7, atol=1e-9 * (1 + np.abs(stored).max())):
                raise RlvError(f"{json_path}: response {name!r} does not reproduce its saved predictions")
            out.surrogates_[name] = model
            out.n_used_[name] = int(meta["n_used"])
            out.n_excluded_[name] = int(meta["n_excluded"])
        return out


# --- accuracy (Table 9) ---


def accuracy(y_true: Any, y_pred: Any) -> dict[str, float]:
    """RMSE, R^2, max |error| and n over the pairs where both values are finite.

    R^2 = 1 - SSE / SST around the mean of y_true (can be negative: worse than the mean);
    NaN when y_true is constant.
    """
    y_true = np.asarray(y_true, dtype=float).ravel()
    y_pred = np.asarray(y_pred, dtype=float).ravel()
    if y_true.shape != y_pred.shape:
        raise RlvError(f"accuracy: {y_true.size} true values but {y_pred.size} predictions")
    keep = np.isfinite(y_true) & np.isfinite(y_pred)
    if not keep.any():
        raise RlvError("accuracy: no pair of finite true and predicted values")
    truth, error = y_true[keep], y_pred[keep] - y_true[keep]
    sse = float(error @ error)
    sst = float(np.sum((truth - truth.mean()) ** 2))
    return {
        "rmse": math.sqrt(sse / truth.size),
        "r2": r2_score(sse, sst),
        "max_abs_error": float(np.max(np.abs(error))),
        "n": int(truth.size),
    }
