# Model: recurrent (GRU) actor and critic, 1 layer of 64 with tanh.
defaults:
  - base_model
  - _self_

name: gru
hidden: 64
layers: 1
activation: tanh
