# Logger: Weights & Biases, offline by default (`wandb sync` later; logger.mode=online to stream).
defaults:
  - base_logger
  - _self_

name: wandb
mode: offline
