# Logger: none (console only).
defaults:
  - base_logger
  - _self_

name: none
