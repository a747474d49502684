"""Is α calibrated? The coverage of the policies' obstacle predictions,
``python -m riskenv.calibrate`` (:mod:`riskenv.calibrate.calibration`)."""

from riskenv.calibrate.calibration import Calibration, run, save, summarise
from riskenv.calibrate.cli import build_parser, main

__all__ = ["Calibration", "build_parser", "main", "run", "save", "summarise"]
