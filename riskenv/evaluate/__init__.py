"""The evaluation harness: :func:`run` and its command line, ``python -m riskenv.evaluate``
(:mod:`riskenv.evaluate.evaluation`, :mod:`riskenv.evaluate.execution`,
:mod:`riskenv.evaluate.cli`)."""

from riskenv.evaluate.cli import main
from riskenv.evaluate.evaluation import GRID_FIELDS, Evaluation, check_alpha
from riskenv.evaluate.execution import evaluate, execute, run

__all__ = ["GRID_FIELDS", "Evaluation", "check_alpha", "evaluate", "execute", "main", "run"]
