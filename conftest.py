"""Root pytest configuration: notebooks run at their tiny budget under the test suite."""

import os

os.environ.setdefault("DECIMSAP_NOTEBOOK_BUDGET", "tiny")
