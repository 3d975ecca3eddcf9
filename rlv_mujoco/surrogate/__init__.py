"""RBF surrogate models of the landing responses (docs/method.md section 4; the paper's Table 9, Fig. 9).

:class:`RBFSurrogate` is one response's model, following scikit-learn's estimator contract
(hyperparameters in the constructor, ``fit(X, y)`` returns self, ``predict(X)`` takes arrays,
fitted attributes end in ``_``). Inputs are scaled to [0, 1] by the design bounds; the model is
:class:`scipy.interpolate.RBFInterpolator`. Kernel, shape parameter (epsilon, for the kernels that
have one), smoothing and output transform are chosen by k-fold cross-validation, minimising the
pooled out-of-fold RMSE in the response's own units; the whole table of candidates is kept.

:class:`SurrogateSet` is one model per response, fitted from a DOE's inputs and a dict of response
arrays (NaN = a failed sample, excluded and counted per response), saved as JSON + NPZ (no pickle)
and reloaded by refitting the interpolators, which is deterministic: on the same machine and
library versions the reloaded predictions are ``np.array_equal`` to the saved ones.

:func:`accuracy` gives the Table 9 numbers (:func:`rlv_mujoco.report.plot_predicted_vs_actual`
draws Fig. 9).

The package's modules: ``rbf`` (:class:`RBFSurrogate` and its kernels) and ``sets``
(:class:`SurrogateSet`, :func:`accuracy`); every name is importable from ``rlv_mujoco.surrogate``.
"""

from .rbf import (
    FILE_FORMAT, FILE_VERSION, MIN_DEGREE, N_CHECK_POINTS, OUTPUT_TRANSFORMS, SCALE_FREE_KERNELS, SHAPE_KERNELS,
    RBFSurrogate,
)
from .sets import SurrogateSet, accuracy

__all__ = [
    "RBFSurrogate",
    "SurrogateSet",
    "accuracy",
    "SCALE_FREE_KERNELS",
    "SHAPE_KERNELS",
    # module attributes of rlv_mujoco.surrogate before it was a package
    "MIN_DEGREE",
    "OUTPUT_TRANSFORMS",
    "FILE_FORMAT",
    "FILE_VERSION",
    "N_CHECK_POINTS",
]
