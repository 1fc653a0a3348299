# Logger: CSV files in the run directory.
defaults:
  - base_logger
  - _self_

name: csv
