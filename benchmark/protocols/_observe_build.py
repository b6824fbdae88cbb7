"""The cffi build of ``morphbench.protocols._observe``: PPO's observation step in one C call.

At every vector step PPO folds the new observations into its running mean and variance and
normalises them with the updated statistics: about 22 numpy calls on a few hundred numbers, whose
per-call cost is most of their time (:func:`morphbench.protocols.ppo.update_and_normalise`).
``mb_observe`` does the same arithmetic in one call: every operation of
:meth:`~morphbench.protocols.ppo.RunningMeanStd.update` and
:func:`~morphbench.protocols.ppo.normalise` in numpy's order and precision (float32 where
numpy computes in float32, the sums over the rows from 0 in row order as ``np.add.reduce``
along axis 0, ``np.maximum``'s and ``np.minimum``'s ties going to the bound), compiled with
``-ffp-contract=off`` so that no multiply and add fuse. The results are numpy's to the bit
(tests/protocols/test_ppo.py compares both paths).

setup.py builds it as an optional extension, like the simulator's step helper (where it cannot
be built, PPO uses the numpy path, with identical results); a developer can build it in place
with ``python benchmark/protocols/_observe_build.py``, which writes
``benchmark/protocols/_observe*.so``.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import cffi

MODULE = "morphbench.protocols._observe"
"""Import name of the compiled helper."""

PROTOTYPES = """
double mb_observe(const float *batch, int rows, int columns, double *mean, double *var, double count,
                  double epsilon, double clip, float *out);
"""
"""``mb_observe``: fold ``batch`` (``rows`` x ``columns``, C order) into ``mean`` and ``var`` (in
place) with prior pseudo-count ``count``, write the normalised and clipped batch to ``out`` and
return the new count."""

FUNCTIONS = r"""
double mb_observe(const float *batch, int rows, int columns, double *mean, double *var, double count,
                  double epsilon, double clip, float *out) {
    /* RunningMeanStd.update: total, batch_count / total and count * batch_count / total in doubles */
    const double n = (double)rows;
    const float n_float = (float)rows;
    const double total = count + n;
    const double share = n / total;
    const double cross = count * n / total;
    for (int j = 0; j < columns; j++) {
        float sum = 0.0f;                                  /* np.add.reduce(batch, axis=0) */
        for (int i = 0; i < rows; i++) sum += batch[i * columns + j];
        const float batch_mean = sum / n_float;            /* batch_mean /= batch_count */
        float squares = 0.0f;
        for (int i = 0; i < rows; i++) {
            float deviation = batch[i * columns + j] - batch_mean;
            deviation *= deviation;
            squares += deviation;
        }
        float batch_var = squares / n_float;
        double delta = (double)batch_mean - mean[j];
        double m2 = var[j] * count;
        batch_var *= n_float;                              /* float32, as numpy's in-place product */
        m2 += (double)batch_var;
        mean[j] = mean[j] + delta * share;
        delta *= delta;
        delta *= cross;
        m2 += delta;
        var[j] = m2 / total;
    }
    /* normalise: (observation - mean) / sqrt(var + epsilon), clipped, cast to float32 */
    const double low = -clip;
    for (int j = 0; j < columns; j++) {
        const double scale = sqrt(var[j] + epsilon);
        for (int i = 0; i < rows; i++) {
            double x = (double)batch[i * columns + j] - mean[j];
            x /= scale;
            if (x <= low) x = low;                         /* np.maximum: a tie gives the bound, NaN stays */
            if (x >= clip) x = clip;                       /* np.minimum likewise */
            out[i * columns + j] = (float)x;
        }
    }
    return total;
}
"""

ffibuilder = cffi.FFI()
ffibuilder.cdef(PROTOTYPES)
ffibuilder.set_source(MODULE, "#include <math.h>\n" + FUNCTIONS, extra_compile_args=["-ffp-contract=off"])


def build_in_place() -> Path:
    """Compile the helper next to this file (a developer's build); returns the library's path."""
    here = Path(__file__).resolve().parent
    with tempfile.TemporaryDirectory() as scratch:
        built = Path(ffibuilder.compile(tmpdir=scratch))
        target = here / built.name
        shutil.move(built, target)
    return target


if __name__ == "__main__":
    print(build_in_place())
