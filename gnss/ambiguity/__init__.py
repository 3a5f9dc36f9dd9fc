"""Integer carrier-phase ambiguity resolution: (M)LAMBDA search, validation, partial fixing.

Self-contained (numpy, numba only). Ambiguities in cycles, covariances in cycles^2.
Entry points: :func:`lambda_search` (m best integer candidates) and :func:`resolve` (search,
ratio test, success-rate gate, partial ambiguity resolution; what an RTK filter calls).
"""

from gnss.ambiguity.lambda_ import Decorrelation, LambdaResult, compile_kernels, decorrelate, lambda_search
from gnss.ambiguity.partial import FixResult, resolve
from gnss.ambiguity.validate import ratio_threshold, ratio_value, success_rate

__all__ = ["Decorrelation", "FixResult", "LambdaResult", "compile_kernels", "decorrelate", "lambda_search",
           "ratio_threshold", "ratio_value", "resolve", "success_rate"]
