"""``python -m bench`` (``make bench``): the whole benchmark suite, one table (:mod:`bench.suite`)."""

import sys

from bench.suite import main

sys.exit(main())
