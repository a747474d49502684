"""Is α calibrated? The coverage of the policies' obstacle predictions,
``python -m riskenv.calibrate`` (:mod:`riskenv.calibrate.calibration`)."""

from riskenv.calibrate.calibration import Calibration, build_parser, main, run, save, summarise

__all__ = ["Calibration", "build_parser", "main", "run", "save", "summarise"]
