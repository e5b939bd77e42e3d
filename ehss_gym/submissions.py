"""The former path of `ehss_gym.benchmark.submissions`, kept because code written against the earlier layout
imports `ehss_gym.submissions` (`load_policy`, `export_sb3_model`, ...): this name is that module itself, so
attributes set on either are seen by both."""

import sys

from .benchmark import submissions

sys.modules[__name__] = submissions
