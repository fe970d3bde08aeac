"""``python -m vilc_tasks.bench``: same as the ``vilc-bench`` command."""
from vilc_tasks.bench.cli import main

raise SystemExit(main())
