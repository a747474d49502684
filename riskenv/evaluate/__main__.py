"""``python -m riskenv.evaluate``: the harness's command line."""

from riskenv.evaluate.cli import main

raise SystemExit(main())
