"""``python -m riskenv.calibrate``: the calibration command line."""

from riskenv.calibrate.cli import main

raise SystemExit(main())
