"""``python -m riskenv.calibrate``: the calibration command line."""

from riskenv.calibrate.calibration import main

raise SystemExit(main())
