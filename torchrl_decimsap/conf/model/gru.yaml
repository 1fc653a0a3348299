# Model: recurrent (GRU) actor and critic, 1 layer of 64 with tanh, trained over chunks of 32 steps.
defaults:
  - base_model
  - _self_

name: gru
hidden: 64
layers: 1
activation: tanh
sequence_length: 32  # back-propagation through time over chunks of 32 steps (SPEC.md section 5)
