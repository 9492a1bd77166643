"""`python -m sim ...` is the same as the `sim` console script."""

import gc

gc.disable()  # the imports build objects that live to the end: no collections (main enables)

from .cli import main  # noqa: E402

raise SystemExit(main())
