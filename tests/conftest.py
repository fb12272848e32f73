"""Suite-wide settings: under CI the property tests draw the same examples every run (derandomized),
so a red CI always reproduces; locally they explore new examples each run."""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
