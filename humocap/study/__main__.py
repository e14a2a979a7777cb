"""``python -m humocap.study ...``: the study's command line (:func:`humocap.study.main`)."""

import sys

from . import main

sys.exit(main())
