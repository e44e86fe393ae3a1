"""Modal identification per dwell and flutter prediction from subcritical dwells (issue 29).

``identify_dwell`` (SSI-cov with a stabilisation diagram and block-bootstrap sds), ``predict_flutter`` (damping
extrapolation, Zimmerman-Weissenburger, ARMA/Jury, the Noiray envelope test) and ``predict_from_recording``
(the ``analysis predict-flutter --json`` document). See ``docs/CLEARANCE.md``, "Methods".
"""

from analysis.prediction.identify import DwellIdentification, IdentifiedMode, identify_dwell
from analysis.prediction.predict import predict_flutter
from analysis.prediction.result import FlutterPrediction
from analysis.prediction.recording import predict_from_recording

__all__ = ["IdentifiedMode", "DwellIdentification", "FlutterPrediction", "identify_dwell", "predict_flutter",
           "predict_from_recording"]
